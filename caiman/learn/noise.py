"""Colored (1/f^beta) action noise for PPO exploration (Eberhard et al. 2023; Hollenstein et al. 2024).

`ColoredNoise` keeps one unit-variance sequence per env and action dimension, one episode long, drawn
by spectral shaping of white noise; `ColoredGaussianDistribution` is rsl-rl's GaussianDistribution
with its rollout samples taken as mean + std * colored noise.

Wiring into rsl-rl 5.5 (`resolve_callable` accepts "module:Class"):

    actor_cfg["distribution_cfg"] = {
        "class_name": "caiman.learn.noise:ColoredGaussianDistribution",
        "init_std": 1.0, "std_type": "scalar",
        # optional here; otherwise call dist.noise.configure(num_envs, num_actions, length, beta, seed)
        "num_envs": N, "length": task.episode_steps, "beta": method.noise_beta, "seed": seed,
    }
    dist = alg.get_policy().distribution      # PPO._raw_actor.distribution (also when compiled)
    ... rollout under torch.inference_mode: alg.act(obs); env.step; alg.process_env_step(...)
    dist.noise.reset(dones.nonzero().flatten())   # after every env step, before the next act
    checkpoint: dist.noise.state_dict() / load_state_dict() beside alg.save() (the noise is not in
    the actor's state_dict, so actor weights load into a plain GaussianDistribution and back).
"""

from __future__ import annotations

import torch
from torch import Tensor

from caiman.learn.distribution import BoundedGaussianDistribution


def spectral_gains(length: int, beta: float) -> Tensor:
    """Amplitude gains |f|^(-beta/2) for the rfft bins of a sequence of `length` steps, scaled so the
    shaped sequence has unit variance. The DC bin takes the gain of the lowest nonzero frequency 1/T
    (as the `colorednoise` package does), so beta = 0 gives white noise exactly."""
    freqs = torch.fft.rfftfreq(length, dtype=torch.float64)
    freqs[0] = 1.0 / length
    gains = freqs ** (-beta / 2)
    # Var(y_t) = (1/T) sum over all T bins of gain^2; the rfft bins 1..ceil(T/2)-1 stand for two bins each.
    power = gains.square()
    full = power.sum() + power[1 : (length + 1) // 2].sum()
    return gains / torch.sqrt(full / length)


def autocorrelation(length: int, beta: float, lag: int) -> float:
    """Expected lag-`lag` autocorrelation E[y_t y_{t+lag}] of the generated (circularly stationary) noise."""
    power = spectral_gains(length, beta).square()
    k = torch.arange(power.shape[0], dtype=torch.float64)
    weight = torch.full_like(power, 2.0)
    weight[0] = 1.0
    if length % 2 == 0:
        weight[-1] = 1.0
    cos = torch.cos(2 * torch.pi * k * lag / length)
    return float((weight * power * cos).sum() / (weight * power).sum())


# Rollouts run under inference_mode; state made there could not be updated in place afterwards.
_outside_inference = torch.inference_mode(False)


class ColoredNoise:
    """Per-env time-correlated unit Gaussian noise with power spectrum ~ 1/f^beta.

    sample() returns each env's noise at its current step and advances it; reset(env_ids) draws new
    sequences for envs whose episode ended; an env that runs past `length` steps gets a new sequence.
    Deterministic from its own CPU generator. Built without num_envs it is unconfigured until
    `configure(...)` (rsl-rl builds the distribution before the trainer knows the run).
    """

    def __init__(
        self,
        num_envs: int | None = None,
        num_actions: int | None = None,
        length: int = 100,
        beta: float = 0.5,
        seed: int = 0,
    ) -> None:
        self.num_envs = self.num_actions = None
        self.length, self.beta = length, float(beta)
        if num_envs is not None and num_actions is not None:
            self.configure(num_envs, num_actions, length, beta, seed)

    @property
    def configured(self) -> bool:
        return self.num_envs is not None

    @_outside_inference
    def configure(self, num_envs: int, num_actions: int, length: int, beta: float, seed: int) -> None:
        """Size the source and draw every env's first sequence."""
        if length < 2:
            raise ValueError(f"length must be >= 2, not {length}")
        self.num_envs, self.num_actions, self.length, self.beta = num_envs, num_actions, length, float(beta)
        self.generator = torch.Generator().manual_seed(int(seed))
        self.gains = spectral_gains(length, beta).to(torch.float32)
        self.sequences = self._draw(num_envs)
        self.index = torch.zeros(num_envs, dtype=torch.long)

    def _draw(self, n: int) -> Tensor:
        white = torch.randn(n, self.num_actions, self.length, generator=self.generator)
        return torch.fft.irfft(torch.fft.rfft(white) * self.gains, n=self.length)

    @_outside_inference
    def sample(self) -> Tensor:
        """The noise at each env's current step, (num_envs, num_actions); advances every env by one."""
        if not self.configured:
            raise RuntimeError("ColoredNoise is not configured: call configure(num_envs, num_actions, ...)")
        done = (self.index >= self.length).nonzero().flatten()
        if done.numel():
            self.reset(done)
        out = self.sequences[torch.arange(self.num_envs), :, self.index]
        self.index += 1
        return out

    @_outside_inference
    def reset(self, env_ids: Tensor) -> None:
        """New sequences from step 0 for the envs with these indices (M,)."""
        env_ids = torch.as_tensor(env_ids).cpu().flatten().long()
        if env_ids.numel() == 0 or not self.configured:
            return
        self.sequences[env_ids] = self._draw(env_ids.numel())
        self.index[env_ids] = 0

    def state_dict(self) -> dict:
        if not self.configured:
            return {}
        return {
            "sequences": self.sequences.clone(),
            "index": self.index.clone(),
            "generator": self.generator.get_state(),
            "beta": self.beta,
        }

    @_outside_inference
    def load_state_dict(self, sd: dict) -> None:
        if not self.configured:
            raise RuntimeError("configure the ColoredNoise before loading its state")
        if tuple(sd["sequences"].shape) != tuple(self.sequences.shape) or sd["beta"] != self.beta:
            raise ValueError(
                f"saved noise {tuple(sd['sequences'].shape)}, beta {sd['beta']} does not match "
                f"{tuple(self.sequences.shape)}, beta {self.beta}"
            )
        self.sequences = sd["sequences"].clone()
        self.index = sd["index"].clone()
        self.generator.set_state(sd["generator"])


class ColoredGaussianDistribution(BoundedGaussianDistribution):
    """rsl-rl's GaussianDistribution (same learned std, log_prob, entropy, KL) sampling colored noise
    (and, with `bound`, the bounded mean of caiman.learn.distribution).

    sample() is mean + std * noise.sample() when the gradient is off (PPO.act, which rollouts run under
    torch.inference_mode). With the gradient on, i.e. the forward pass of PPO.update over minibatches,
    whose sample is discarded, it is rsl-rl's white Gaussian sample and the per-env sequences do not
    move. The colored samples are marginally N(mean, std^2), so the Gaussian log_prob is the one PPO's
    ratio needs (as in Eberhard et al.). `noise` always exists: configured here when num_envs is given,
    otherwise by the trainer with `noise.configure(...)` before the first rollout.
    """

    def __init__(
        self,
        output_dim: int,
        init_std: float = 1.0,
        std_range: tuple[float, float] = (1e-6, 1e6),
        std_type: str = "scalar",
        learn_std: bool = True,
        num_envs: int | None = None,
        length: int = 100,
        beta: float = 0.5,
        seed: int = 0,
        bound: list[float] | None = None,
    ) -> None:
        super().__init__(output_dim, init_std, std_range, std_type, learn_std, bound)
        self.noise = ColoredNoise(num_envs, output_dim if num_envs is not None else None, length, beta, seed)

    def sample(self) -> Tensor:
        if torch.is_grad_enabled():
            return super().sample()
        mean, std = self.mean, self.std
        if not self.noise.configured:
            raise RuntimeError(
                "colored noise not configured: pass num_envs in distribution_cfg or call "
                "distribution.noise.configure(...) before the first rollout"
            )
        if mean.shape != (self.noise.num_envs, self.noise.num_actions):
            raise ValueError(
                f"colored noise holds ({self.noise.num_envs}, {self.noise.num_actions}) but the mean is "
                f"{tuple(mean.shape)}"
            )
        return mean + std * self.noise.sample().to(mean)
