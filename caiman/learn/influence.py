"""Causal action influence (CAI) of the HL command on the object's next position.

r_CAI(s) = (1/K) sum_i KL(N(mu_i, sigma^2 I) || (1/K) sum_k N(mu_k, sigma^2 I)), mu_k = f(s, a_k), with
a_k ~ U[v_r +- deviation] (the achievable velocities); the KL of a Gaussian to a mixture is the mean of
Durrieu et al.'s (2012) variational upper bound U and product lower bound L (clamped at 0). All
means equal gives 0; for a small spread of the means r_CAI ~ tr(Cov_k mu_k) / (2 sigma^2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from caiman.learn.dynamics import DynamicsModel


def sample_achievable(
    velocity: Tensor, K: int, deviation: Sequence[float] | Tensor, generator: torch.Generator
) -> Tensor:
    """K velocities per row, uniform in velocity +- deviation: (N, 3) -> (N, K, 3)."""
    dev = torch.as_tensor(deviation, dtype=velocity.dtype, device=velocity.device)
    u = torch.rand(velocity.shape[0], K, velocity.shape[-1], generator=generator, device=generator.device)
    return velocity[:, None, :] + (2 * u.to(velocity) - 1) * dev


def pairwise_sq_dist(means: Tensor) -> Tensor:
    """D_ik = |mu_i - mu_k|^2: (N, K, d) -> (N, K, K).

    The |a|^2 + |b|^2 - 2ab expansion (one batched matmul) cancels in float32 when the spread is tiny
    relative to the means, so the means are centred per row first: then |a|^2 is of the order of the
    spread itself and the expansion keeps ~1e-6 relative precision (tested against float64).
    """
    x = means - means.mean(dim=1, keepdim=True)
    sq = x.square().sum(-1)
    dist = torch.baddbmm(sq[:, :, None] + sq[:, None, :], x, x.transpose(1, 2), alpha=-2.0)
    return dist.clamp_min_(0.0)


def _neg_log_mean_exp(dist: Tensor, scale: float) -> Tensor:
    """-log((1/K) sum_k exp(-scale D_ik)), exact for tiny spreads.

    Since D_ii = 0, the mean lies in [1/K, 1]; log1p(mean(expm1(.))) keeps full relative precision where
    log K - logsumexp cancels to a few float32 ulps (CAI ~ 1e-4 at sigma = 1.6 m).
    """
    return -torch.log1p(torch.expm1(dist * -scale).mean(dim=-1))


def cai_bounds(means: Tensor, sigma: float) -> tuple[Tensor, Tensor]:
    """Per-component upper and lower bounds (U_i, L_i) of KL(N_i || mixture): (N, K, d) -> 2 x (N, K)."""
    d = means.shape[-1]
    dist = pairwise_sq_dist(means)
    upper = _neg_log_mean_exp(dist, 1 / (2 * sigma**2))
    lower = (0.5 * d * (math.log(2) - 1) + _neg_log_mean_exp(dist, 1 / (4 * sigma**2))).clamp_min(0)
    return upper, lower


def cai_closed_form(means: Tensor, sigma: float) -> Tensor:
    """r_CAI = mean_i (U_i + L_i) / 2 for K predicted means per row: (N, K, d) -> (N,)."""
    upper, lower = cai_bounds(means, sigma)
    return 0.5 * (upper + lower).mean(dim=-1)


def adaptive_weight(r: Tensor, w2b: float, alpha1: float, alpha2: float) -> Tensor:
    """The paper's CAI weight w2 = w2b + max(0, r - alpha1) / alpha2."""
    return w2b + (r - alpha1).clamp(min=0) / alpha2


class CAIEstimator:
    """r_CAI(s_h) from a DynamicsModel: K achievable velocities around each state's robot velocity.

    Its own generator (seeded from the run seed) draws the velocities, so the bonus is reproducible and
    independent of torch's global RNG; save it with state_dict() for exact resume.
    """

    def __init__(
        self,
        model: DynamicsModel,
        K: int,
        deviation: Sequence[float],
        sigma: float,
        seed: int,
        device: str | torch.device = "cpu",
    ) -> None:
        self.model = model
        self.K = int(K)
        self.deviation = tuple(float(x) for x in deviation)
        self.sigma = float(sigma)
        self.generator = torch.Generator(device=torch.device(device))
        self.generator.manual_seed(int(seed))

    @property
    def dt(self) -> float:
        return self.model.dt

    @torch.no_grad()
    def __call__(self, state: Tensor) -> Tensor:
        """state (N, 12) -> r_CAI (N,); one batched model call on N*K inputs."""
        actions = sample_achievable(state[:, 6:9], self.K, self.deviation, self.generator)
        # CAI is translation invariant: use displacements, finer than absolute positions in float32.
        means = self.model.displacement(state[:, None, :], actions)
        return cai_closed_form(means, self.sigma)

    def state_dict(self) -> dict:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, sd: dict) -> None:
        self.generator.set_state(sd["generator"])
