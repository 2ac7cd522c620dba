"""The training loop: rsl-rl PPO on the batched MuJoCo env, with CAI, dynamics learning and evaluation.

One iteration: a rollout of `steps_per_iteration` HL steps, the method's reward terms (CAI from the
dynamics model on the reached state), the PPO update, then dynamics training on the replay buffer.
Every `eval_interval` iterations (and before the first), a deterministic evaluation on a separate env,
then the caller's `on_eval` hook (orchestration renders and uploads a GIF there).

Nothing here looks anything up: the Go2's low-level policy arrives loaded (`lowlevel_policy`, a
caiman.sim.lowlevel.go2_policy.Go2Policy) and serves the training env, every evaluation and every hook.

The loop itself (rollout, update, buffered metrics, atomic checkpoints, exact resume) is
caiman.learn.loop's, shared with the low-level trainer; this module fills in its hooks.
"""

from __future__ import annotations

import contextlib
import io
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from rsl_rl.algorithms import PPO

from caiman import faults
from caiman.learn.loop import MetricSink, OnPolicyLoop
from caiman.learn.rewards import RewardComposer, StepContext
from caiman.sim.layout import POLICY, STATE
from caiman.spec import RunSpec

if TYPE_CHECKING:
    from caiman.sim.evaluate import EvalResult
    from caiman.sim.lowlevel.go2_policy import Go2Policy

SATURATED = 0.999  # a command component at or beyond this share of its limit counts as saturated


EvalHook = Callable[[int, "EvalResult", Callable], None]
"""on_eval(iteration, result, policy): called after each evaluation with the deterministic policy."""


@dataclass
class TrainResult:
    iterations: int
    final_success: float
    evals: list[tuple[int, float]] = field(default_factory=list)
    wall_s: float = 0.0


def rsl_config(run: RunSpec) -> dict[str, Any]:
    """rsl-rl 5.x runner/algorithm config resolved from the RunSpec (class names are constants, never user input)."""
    t, m = run.train, run.method
    distribution = {
        "class_name": "GaussianDistribution",
        "init_std": t.ppo.init_noise_std,
        "std_type": "scalar",
    }
    if m.noise_beta > 0:
        distribution["class_name"] = "caiman.learn.noise:ColoredGaussianDistribution"
    if t.action.bound == "tanh":
        if m.noise_beta == 0:
            distribution["class_name"] = "caiman.learn.distribution:BoundedGaussianDistribution"
        lim = run.task.command_limits
        distribution["bound"] = [lim.vx, lim.vy, lim.wz]
    obs_groups: dict[str, list[str]] = {"actor": ["policy"], "critic": ["critic"]}
    rnd_cfg = None
    if m.bonus == "rnd":
        obs_groups["rnd_state"] = ["full" if m.rnd_state == "full" else "object"]
        rnd_cfg = {
            "weight": m.w4,
            "learning_rate": m.rnd.learning_rate,
            "num_outputs": m.rnd.num_outputs,
            "predictor_hidden_dims": list(m.rnd.predictor_hidden_dims),
            "target_hidden_dims": list(m.rnd.target_hidden_dims),
            "state_normalization": m.rnd.state_normalization,
            "reward_normalization": m.rnd.reward_normalization,
        }
    return ppo_runner_config(t, obs_groups, distribution, rnd_cfg)


def ppo_runner_config(
    train: Any, obs_groups: dict[str, list[str]], distribution: dict[str, Any], rnd_cfg: dict | None = None
) -> dict[str, Any]:
    """The rsl-rl runner dict from a training budget (steps_per_iteration, checkpoint_interval, policy,
    ppo: caiman's TrainSpec or the low level's): normalised MLP actor and critic, PPO."""
    ppo = train.ppo
    return {
        "num_steps_per_env": train.steps_per_iteration,
        "save_interval": train.checkpoint_interval,
        "obs_groups": obs_groups,
        "multi_gpu": None,
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": list(train.policy.actor_hidden_dims),
            "activation": train.policy.activation,
            "obs_normalization": train.policy.obs_normalization,
            "distribution_cfg": distribution,
        },
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": list(train.policy.critic_hidden_dims),
            "activation": train.policy.activation,
            "obs_normalization": train.policy.obs_normalization,
        },
        "algorithm": {
            "class_name": "PPO",
            "learning_rate": ppo.learning_rate,
            "num_learning_epochs": ppo.num_learning_epochs,
            "num_mini_batches": ppo.num_mini_batches,
            "clip_param": ppo.clip_param,
            "gamma": ppo.gamma,
            "lam": ppo.lam,
            "value_loss_coef": ppo.value_loss_coef,
            "entropy_coef": ppo.entropy_coef,
            "max_grad_norm": ppo.max_grad_norm,
            "desired_kl": ppo.desired_kl,
            "schedule": ppo.schedule,
            "rnd_cfg": rnd_cfg,
        },
    }


@dataclass
class _Step:
    """One HL step, from `_env_step` to `_record`."""

    state: torch.Tensor
    dones: torch.Tensor
    extras: dict
    command: torch.Tensor
    rewards: torch.Tensor
    terms: dict[str, torch.Tensor]
    cai: torch.Tensor | None


class Trainer(OnPolicyLoop):
    """Trains one RunSpec. `train()` resumes from `workdir/checkpoint.pt` when it exists."""

    kind = "run"

    def __init__(
        self,
        run: RunSpec,
        workdir: Path,
        sink: MetricSink | None = None,
        nthread: int | None = None,
        residual_init: Path | None = None,
        progress: Callable[[int, dict[str, float]], None] | None = None,
        owner: str | None = None,
        lowlevel_policy: Go2Policy | None = None,
        on_eval: EvalHook | None = None,
    ):
        """`owner`: the id of the tracked run this trainer writes for (MLflow's run id); it is recorded
        in every checkpoint, and a checkpoint recorded for another owner is refused.
        `lowlevel_policy`: the Go2's LL policy, loaded by the caller (a Go2 task needs one; a run keeps
        the copy it pinned, caiman.orchestrate.lowlevel_policy). `on_eval`: see EvalHook."""
        from caiman.learn.dynamics import DynamicsLearner
        from caiman.learn.influence import CAIEstimator
        from caiman.sim.backend import make_env, torch_device

        self.run = run
        self.workdir = Path(workdir)
        self.sink = sink
        self.owner = owner
        self.progress = progress
        self.spec_hash = run.hash
        self.iterations = run.train.iterations
        self.checkpoint_interval = run.train.checkpoint_interval
        self.steps_per_iteration = run.train.steps_per_iteration
        self.nthread = nthread or os.cpu_count() or 1
        torch.set_num_threads(self.nthread)
        torch.manual_seed(run.seed)

        self.lowlevel_policy = lowlevel_policy
        self.on_eval = on_eval
        # train.backend/device: the C PushEnv or MuJoCo Warp's WarpPushEnv (caiman.sim.backend). On
        # device cuda (UNTESTED: no GPU where this was written) the env, PPO, CAI and the dynamics
        # learner take the device; the reward terms, noise source and evaluation bookkeeping follow
        # the tensors they are given
        self.device = torch.device(torch_device(run.train.device))
        self.env = make_env(
            run.task,
            run.train.num_envs,
            seed=run.seed,
            nthread=self.nthread,
            lowlevel_policy=self.lowlevel_policy,
            backend=run.train.backend,
            device=run.train.device,
        )
        self.obs = self.env.get_observations()
        with contextlib.redirect_stdout(io.StringIO()):  # construct_algorithm prints the models
            self.alg: PPO = PPO.construct_algorithm(self.obs, self.env, rsl_config(run), str(self.device))
        self.rewards = RewardComposer(run.method, run.task.hl_dt)
        self.limits = torch.tensor(
            [run.task.command_limits.vx, run.task.command_limits.vy, run.task.command_limits.wz],
            device=self.device,
        )

        self.dynamics = None
        self.cai = None
        if run.method.bonus == "cai":
            self.dynamics = DynamicsLearner(
                run.method.dynamics,
                run.train.dynamics,
                dt=run.task.hl_dt,
                eps_p=run.method.eps_p,
                seed=run.seed,
                device=self.device,
            )
            if residual_init is not None:
                self.dynamics.load_model(residual_init)
            self.cai = CAIEstimator(
                self.dynamics.model,
                K=run.method.K,
                deviation=run.method.action_deviation,
                sigma=run.method.sigma,
                seed=run.seed,
                device=self.device,
            )
        self.noise = self._noise_source()
        # the previous raw actions, when the action-rate penalty is on them (else it reads the
        # previous clipped command from the observation)
        self.prev_actions: torch.Tensor | None = None
        if run.train.action.rate_penalty_on == "action":
            self.prev_actions = torch.zeros(run.train.num_envs, self.env.num_actions, device=self.device)
        self._init_loop()
        self.evals: list[tuple[int, float]] = []
        self.episode_success: list[float] = []
        self._physics0 = self._cai_s = 0.0

    # ------------------------------------------------------------------ setup

    def _noise_source(self):
        dist = self.alg.get_policy().distribution
        noise = getattr(dist, "noise", None)
        if noise is not None:
            noise.configure(
                num_envs=self.run.train.num_envs,
                num_actions=self.env.num_actions,
                length=self.run.task.episode_steps,
                beta=self.run.method.noise_beta,
                seed=self.run.seed,
            )
        return noise

    def policy_fn(self) -> Callable:
        """The deterministic policy (the actor's mean) on observation TensorDicts."""
        actor = self.alg.get_policy()

        def act(obs):
            with torch.inference_mode():
                return actor(obs)

        return act

    # ------------------------------------------------------------------ loop hooks

    def train(self) -> TrainResult:
        """Run (or resume) to `train.iterations`, evaluating and checkpointing on schedule."""
        start = time.perf_counter()
        self._run_loop()
        final = self.evals[-1][1] if self.evals else float("nan")
        return TrainResult(self.iteration, final, list(self.evals), time.perf_counter() - start)

    def _start(self) -> None:
        """Random initial episode phases (as rsl-rl's init_at_random_ep_len), so that each iteration's
        10 steps see every phase of the 100-step episode instead of the same one in all envs; then
        the evaluation at iteration 0."""
        g = torch.Generator().manual_seed(self.run.seed)
        n, length = self.env.num_envs, int(self.env.max_episode_length)
        self.env.episode_length_buf[:] = torch.randint(0, length, (n,), generator=g).to(self.device)
        self._evaluate()

    def _before_iteration(self) -> None:
        faults.inject(self.run, self.iteration, self.env)

    def _rollout_start(self) -> None:
        self._physics0, self._cai_s = self.env.physics_s, 0.0

    def _after_iteration(self) -> None:
        t = self.run.train
        if self.iteration % t.eval_interval == 0 or self.iteration == t.iterations:
            self._evaluate()

    def _env_step(self, actions: torch.Tensor):
        state = self.obs["state"]
        prev_command = self.obs["policy"][:, POLICY.prev_command]
        obs, _, dones, extras = self.env.step(actions)
        command = torch.clamp(actions, -self.limits, self.limits)
        if self.prev_actions is None:  # w3 sees the executed (clipped) command
            rated, prev_rated = command, prev_command
        else:  # w3 sees the policy's raw sample (0 before an episode's first step)
            rated, prev_rated = actions, self.prev_actions
            self.prev_actions = actions.clone()
            self.prev_actions[dones.bool()] = 0.0
        cai = None
        if self.cai is not None:
            tc = time.perf_counter()
            cai = self.cai(extras["next_state"])
            self._cai_s += time.perf_counter() - tc
        ctx = StepContext(extras["success"], rated, prev_rated, extras["next_state"], cai)
        rewards, terms = self.rewards(ctx)
        return obs, rewards, dones, extras, _Step(state, dones, extras, command, rewards, terms, cai)

    def _record(self, step: _Step, sums: dict[str, float]) -> None:
        extras = step.extras
        if self.dynamics is not None:
            keep = ~extras["unstable"]
            self.dynamics.add(
                step.state[keep],
                extras["achieved_velocity"][keep],
                extras["next_state"][keep, STATE.object_xy],
            )
        done_ids = step.dones.nonzero().flatten()
        if self.noise is not None and len(done_ids):
            self.noise.reset(done_ids)
        for name, value in step.terms.items():
            sums[f"reward/{name}"] += value.mean().item()
        sums["reward/total"] += step.rewards.mean().item()
        if self.alg.rnd is not None:
            sums["reward/rnd"] += self.alg.intrinsic_rewards.mean().item()
        if step.cai is not None:
            sums["cai/mean"] += step.cai.mean().item()
            sums["cai/max"] += step.cai.max().item()
        sums["train/contact_rate"] += extras["contact"].float().mean().item()
        sums["train/command_saturation"] += (
            (step.command.abs() >= self.limits * SATURATED).float().mean().item()
        )
        sums["train/success_step"] += extras["success"].float().mean().item()
        sums["env/unstable_resets"] += extras["unstable"].float().sum().item()
        sums["env/out_of_bounds"] += extras["out_of_bounds"].float().sum().item()
        if len(done_ids):
            sums["_finished"] += len(done_ids)
            sums["_episode_success"] += extras["success"][done_ids].float().sum().item()
            sums["_episode_distance"] += extras["final_distance"][done_ids].sum().item()

    def _metrics(self, sums: dict[str, float], steps: int) -> dict[str, float]:
        counts = ("env/unstable_resets", "env/out_of_bounds")  # totals per iteration, not means
        metrics = {k: v / steps for k, v in sums.items() if not k.startswith("_") and k not in counts}
        metrics["env/unstable_resets"] = sums["env/unstable_resets"]
        if self.run.task.arena is not None:
            metrics["env/out_of_bounds"] = sums["env/out_of_bounds"]
        if sums["_finished"]:
            metrics["episode/success"] = sums["_episode_success"] / sums["_finished"]
            metrics["episode/final_distance"] = sums["_episode_distance"] / sums["_finished"]
        metrics["perf/physics_s"] = self.env.physics_s - self._physics0  # parts of collect_s
        metrics["perf/cai_s"] = self._cai_s
        return metrics

    def _after_update(self, metrics: dict[str, float]) -> None:
        if self.dynamics is not None:
            td = time.perf_counter()
            metrics.update(self.dynamics.update())
            metrics["perf/dynamics_s"] = time.perf_counter() - td

    def _evaluate(self) -> None:
        from caiman.sim.evaluate import eval_seed, evaluate

        t = self.run.train
        self.alg.eval_mode()
        t0 = time.perf_counter()
        act, saturated = self.policy_fn(), []

        def recorded(obs):
            a = act(obs)
            saturated.append((a.abs() >= self.limits * SATURATED).float().mean().item())
            return a

        result = evaluate(
            self.run.task,
            recorded,
            t.eval_episodes,
            min(t.eval_num_envs, t.eval_episodes),
            seed=eval_seed(self.run.seed),
            lowlevel_policy=self.lowlevel_policy,
            backend=t.backend,
            device=t.device,
        )
        self.alg.train_mode()
        self.evals.append((self.iteration, float(result.success_rate)))
        row = {
            "eval/success_rate": float(result.success_rate),
            "eval/final_distance": float(result.final_distances.mean()),
            "eval/command_saturation": float(sum(saturated) / max(1, len(saturated))),
            "perf/eval_s": time.perf_counter() - t0,
        }
        self._merge_pending(self.iteration, row)
        if self.on_eval is not None:
            self.on_eval(self.iteration, result, self.policy_fn())

    def _merge_pending(self, iteration: int, row: dict[str, float]) -> None:
        if self.pending and self.pending[-1][0] == iteration:
            self.pending[-1][1].update(row)
        else:
            self.pending.append((iteration, row))

    # ------------------------------------------------------------------ state

    def _extra_state(self) -> dict[str, Any]:
        return {
            "owner": self.owner,
            "dynamics": self.dynamics.state_dict() if self.dynamics is not None else None,
            "cai": self.cai.state_dict() if self.cai is not None else None,
            "noise": self.noise.state_dict() if self.noise is not None else None,
            "prev_actions": None if self.prev_actions is None else self.prev_actions.clone(),
            "evals": list(self.evals),
        }

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        owner = state.get("owner")  # absent from checkpoints written before owners were recorded
        if owner is not None and self.owner is not None and owner != self.owner:
            raise ValueError(f"checkpoint belongs to tracked run {owner}, not {self.owner}")
        if self.dynamics is not None:
            self.dynamics.load_state_dict(state["dynamics"])
        if self.cai is not None:
            self.cai.load_state_dict(state["cai"])
        if self.noise is not None:
            self.noise.load_state_dict(state["noise"])
        if self.prev_actions is not None:
            self.prev_actions = state["prev_actions"].clone()
        self.evals = list(state["evals"])
