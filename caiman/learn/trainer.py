"""The training loop: rsl-rl PPO on the batched MuJoCo env, with CAI, dynamics learning and evaluation.

One iteration: a rollout of `steps_per_iteration` HL steps, the method's reward terms (CAI from the
dynamics model on the reached state), the PPO update, then dynamics training on the replay buffer.
Every `eval_interval` iterations (and before the first), a deterministic evaluation on a separate env,
then the caller's `on_eval` hook (orchestration renders and uploads a GIF there).

Nothing here looks anything up: the Go2's low-level policy arrives loaded (`lowlevel_policy`, a
caiman.sim.go2_policy.Go2Policy) and serves the training env, every evaluation and every hook.

Metrics are buffered and handed to the sink at each checkpoint together with the checkpoint itself,
so a run killed between checkpoints resumes from the last one and replays the lost iterations
bit-identically: no gaps and no repeated steps.
"""

from __future__ import annotations

import contextlib
import io
import os
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import torch
from rsl_rl.algorithms import PPO

from caiman import faults
from caiman.learn.rewards import RewardComposer, StepContext
from caiman.spec import RunSpec

if TYPE_CHECKING:
    from caiman.sim.evaluate import EvalResult
    from caiman.sim.go2_policy import Go2Policy

POLICY_PREV_ACTION = slice(14, 17)  # previous action inside the HL observation (Table I order)
SATURATED = 0.999  # a command component at or beyond this share of its limit counts as saturated


class ResumeGapError(RuntimeError):
    """A checkpoint that would resume past iterations the run never stored."""


class MetricSink(Protocol):
    """Where a run's results go (a JSONL file here; MLflow in caiman.track)."""

    def last_step(self) -> int:
        """The highest iteration whose metrics are already stored (-1 if none)."""

    def log_metrics(self, rows: list[tuple[int, dict[str, float]]]) -> None:
        """Store metric rows (iteration, {name: value}); called with increasing iterations."""

    def log_checkpoint(self, path: Path, iteration: int) -> None:
        """A checkpoint has been written."""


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


def atomic_torch_save(obj: Any, path: Path) -> None:
    """Write to a temporary file in the same folder, fsync, then rename: a crash keeps the old file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # a full disk must not stay full of our half-written file
        raise
    for stale in path.parent.glob(f".{path.name}.tmp*"):  # left by a writer that was killed mid-write
        with contextlib.suppress(OSError):
            stale.unlink()
    with contextlib.suppress(OSError):  # make the rename itself durable
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _checkpoint_globals() -> list:
    """What a checkpoint may contain beyond tensors and builtins: numpy arrays and tensordicts."""
    import numpy as np
    from tensordict import TensorDict
    from tensordict._reductions import _make_td

    dtypes = {type(np.dtype(c)) for c in "?bhilqBHILQefdgFDG"}
    return [np._core.multiarray._reconstruct, np.ndarray, np.dtype, *dtypes, TensorDict, _make_td]


def load_checkpoint(path: Path) -> dict:
    """torch.load restricted to the types a checkpoint holds: a tampered file cannot run code."""
    with torch.serialization.safe_globals(_checkpoint_globals()):
        return torch.load(path, weights_only=True)


def flush_to_sink(sink: Any, pending: list, checkpoint: Path, iteration: int) -> None:
    """Hand the metric rows not yet in the store and the checkpoint to `sink` (None: drop them),
    then empty `pending`. Rows at or below the sink's last step are skipped: a crash between a
    checkpoint and its flush must not log them twice."""
    if sink is not None:
        last = sink.last_step()
        rows = [(it, m) for it, m in pending if it > last]
        if rows:
            sink.log_metrics(rows)
        sink.log_checkpoint(checkpoint, iteration)
    pending.clear()


class Trainer:
    """Trains one RunSpec. `train()` resumes from `workdir/checkpoint.pt` when it exists."""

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
        from caiman.sim.env import PushEnv

        self.run = run
        self.workdir = Path(workdir)
        self.sink = sink
        self.owner = owner
        self.progress = progress
        self.nthread = nthread or os.cpu_count() or 1
        torch.set_num_threads(self.nthread)
        torch.manual_seed(run.seed)

        self.lowlevel_policy = lowlevel_policy
        self.on_eval = on_eval
        self.env = PushEnv(
            run.task,
            run.train.num_envs,
            seed=run.seed,
            nthread=self.nthread,
            lowlevel_policy=self.lowlevel_policy,
        )
        self.obs = self.env.get_observations()
        with contextlib.redirect_stdout(io.StringIO()):  # construct_algorithm prints the models
            self.alg: PPO = PPO.construct_algorithm(self.obs, self.env, rsl_config(run), "cpu")
        self.rewards = RewardComposer(run.method, run.task.hl_dt)
        self.limits = torch.tensor(
            [run.task.command_limits.vx, run.task.command_limits.vy, run.task.command_limits.wz]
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
            )
            if residual_init is not None:
                self.dynamics.load_model(residual_init)
            self.cai = CAIEstimator(
                self.dynamics.model,
                K=run.method.K,
                deviation=run.method.action_deviation,
                sigma=run.method.sigma,
                seed=run.seed,
            )
        self.noise = self._noise_source()
        # the previous raw actions, when the action-rate penalty is on them (else it reads the
        # previous clipped command from the observation)
        self.prev_actions: torch.Tensor | None = None
        if run.train.action.rate_penalty_on == "action":
            self.prev_actions = torch.zeros(run.train.num_envs, self.env.num_actions)
        self.iteration = 0  # iterations completed
        self.pending: list[tuple[int, dict[str, float]]] = []  # metrics not yet handed to the sink
        self.evals: list[tuple[int, float]] = []
        self.episode_success: list[float] = []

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

    @property
    def checkpoint_path(self) -> Path:
        return self.workdir / "checkpoint.pt"

    def policy_fn(self) -> Callable:
        """The deterministic policy (the actor's mean) on observation TensorDicts."""
        actor = self.alg.get_policy()

        def act(obs):
            with torch.inference_mode():
                return actor(obs)

        return act

    # ------------------------------------------------------------------ loop

    def train(self) -> TrainResult:
        """Run (or resume) to `train.iterations`, evaluating and checkpointing on schedule."""
        start = time.perf_counter()
        t = self.run.train
        if self.checkpoint_path.exists():
            self.load(self.checkpoint_path)
            self._check_no_gap()
            self._flush()
        elif self.iteration == 0:
            self._desynchronize()
            self._evaluate()
        self.alg.train_mode()
        while self.iteration < t.iterations:
            faults.inject(self.run, self.iteration, self.env)
            metrics = self._iteration()
            self.iteration += 1
            self.pending.append((self.iteration, metrics))
            if self.iteration % t.eval_interval == 0 or self.iteration == t.iterations:
                self._evaluate()
            if self.progress:
                self.progress(self.iteration, metrics)
            if self.iteration % t.checkpoint_interval == 0 or self.iteration == t.iterations:
                self.save(self.checkpoint_path)
                self._flush()
        final = self.evals[-1][1] if self.evals else float("nan")
        return TrainResult(self.iteration, final, list(self.evals), time.perf_counter() - start)

    def _check_no_gap(self) -> None:
        """A resume must not skip iterations its sink never stored: the checkpoint's unflushed rows
        have to start right after the sink's last step (or overlap it)."""
        if self.sink is None:
            return
        last = self.sink.last_step()
        first = min((it for it, _ in self.pending), default=self.iteration + 1)
        if last < first - 1:
            raise ResumeGapError(
                f"checkpoint at iteration {self.iteration} holds rows from {first} on, but the run's "
                f"store has iterations up to {last} only: resuming would leave {last + 1}..{first - 1} "
                "untrained in this run"
            )

    def _desynchronize(self) -> None:
        """Random initial episode phases (as rsl-rl's init_at_random_ep_len), so that each iteration's
        10 steps see every phase of the 100-step episode instead of the same one in all envs."""
        g = torch.Generator().manual_seed(self.run.seed)
        n, length = self.env.num_envs, int(self.env.max_episode_length)
        self.env.episode_length_buf[:] = torch.randint(0, length, (n,), generator=g)

    def _iteration(self) -> dict[str, float]:
        steps = self.run.train.steps_per_iteration
        sums: dict[str, float] = defaultdict(float)
        cai_s = policy_s = 0.0
        finished = 0
        physics0 = self.env.physics_s
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(steps):
                state = self.obs["state"]
                prev_command = self.obs["policy"][:, POLICY_PREV_ACTION]
                tp = time.perf_counter()
                actions = self.alg.act(self.obs)
                policy_s += time.perf_counter() - tp
                obs, success_reward, dones, extras = self.env.step(actions)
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
                    cai_s += time.perf_counter() - tc
                ctx = StepContext(extras["success"], rated, prev_rated, extras["next_state"], cai)
                rewards, terms = self.rewards(ctx)
                tp = time.perf_counter()
                self.alg.process_env_step(obs, rewards, dones, extras)
                policy_s += time.perf_counter() - tp
                if self.dynamics is not None:
                    keep = ~extras["unstable"]
                    self.dynamics.add(
                        state[keep], extras["achieved_velocity"][keep], extras["next_state"][keep, 3:5]
                    )
                done_ids = dones.nonzero().flatten()
                if self.noise is not None and len(done_ids):
                    self.noise.reset(done_ids)
                self.obs = obs
                for name, value in terms.items():
                    sums[f"reward/{name}"] += value.mean().item()
                sums["reward/total"] += rewards.mean().item()
                if self.alg.rnd is not None:
                    sums["reward/rnd"] += self.alg.intrinsic_rewards.mean().item()
                if cai is not None:
                    sums["cai/mean"] += cai.mean().item()
                    sums["cai/max"] += cai.max().item()
                sums["train/contact_rate"] += extras["contact"].float().mean().item()
                sums["train/command_saturation"] += (
                    (command.abs() >= self.limits * SATURATED).float().mean().item()
                )
                sums["train/success_step"] += extras["success"].float().mean().item()
                sums["env/unstable_resets"] += extras["unstable"].float().sum().item()
                sums["env/out_of_bounds"] += extras["out_of_bounds"].float().sum().item()
                if len(done_ids):
                    finished += len(done_ids)
                    sums["_episode_success"] += extras["success"][done_ids].float().sum().item()
                    sums["_episode_distance"] += extras["final_distance"][done_ids].sum().item()
            tp = time.perf_counter()
            self.alg.compute_returns(self.obs)
            policy_s += time.perf_counter() - tp
        collect_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        losses = self.alg.update()
        learn_s = time.perf_counter() - t1
        counts = ("env/unstable_resets", "env/out_of_bounds")  # totals per iteration, not means
        metrics = {k: v / steps for k, v in sums.items() if not k.startswith("_") and k not in counts}
        metrics["env/unstable_resets"] = sums["env/unstable_resets"]
        if self.run.task.arena is not None:
            metrics["env/out_of_bounds"] = sums["env/out_of_bounds"]
        if finished:
            metrics["episode/success"] = sums["_episode_success"] / finished
            metrics["episode/final_distance"] = sums["_episode_distance"] / finished
        metrics.update({f"loss/{k}": float(v) for k, v in losses.items()})
        if self.dynamics is not None:
            td = time.perf_counter()
            metrics.update(self.dynamics.update())
            metrics["perf/dynamics_s"] = time.perf_counter() - td
        policy = self.alg.get_policy()
        metrics["policy/action_std"] = float(policy.output_std.detach().mean())
        metrics["policy/learning_rate"] = float(self.alg.learning_rate)
        total_s = time.perf_counter() - t0
        metrics["perf/collect_s"] = collect_s
        metrics["perf/physics_s"] = self.env.physics_s - physics0  # parts of collect_s
        metrics["perf/policy_s"] = policy_s
        metrics["perf/cai_s"] = cai_s
        metrics["perf/learn_s"] = learn_s
        metrics["perf/steps_per_s"] = self.env.num_envs * steps / total_s
        return metrics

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

    def _flush(self) -> None:
        flush_to_sink(self.sink, self.pending, self.checkpoint_path, self.iteration)

    # ------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically: models, optimisers, RNGs, env, pending metrics."""
        return {
            "iteration": self.iteration,
            "spec_hash": self.run.hash,
            "owner": self.owner,
            "alg": self.alg.save(),
            "learning_rate": self.alg.learning_rate,
            "dynamics": self.dynamics.state_dict() if self.dynamics is not None else None,
            "cai": self.cai.state_dict() if self.cai is not None else None,
            "noise": self.noise.state_dict() if self.noise is not None else None,
            "prev_actions": None if self.prev_actions is None else self.prev_actions.clone(),
            "env": self.env.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "pending": list(self.pending),
            "evals": list(self.evals),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["spec_hash"] != self.run.hash:
            raise ValueError(f"checkpoint belongs to run {state['spec_hash']}, not {self.run.hash}")
        owner = state.get("owner")  # absent from checkpoints written before owners were recorded
        if owner is not None and self.owner is not None and owner != self.owner:
            raise ValueError(f"checkpoint belongs to tracked run {owner}, not {self.owner}")
        self.alg.load(state["alg"], None, strict=True)
        self.alg.learning_rate = state["learning_rate"]
        if self.dynamics is not None:
            self.dynamics.load_state_dict(state["dynamics"])
        if self.cai is not None:
            self.cai.load_state_dict(state["cai"])
        if self.noise is not None:
            self.noise.load_state_dict(state["noise"])
        if self.prev_actions is not None:
            self.prev_actions = state["prev_actions"].clone()
        self.env.load_state_dict(state["env"])
        self.obs = self.env.get_observations()  # the env state holds the current observations
        torch.set_rng_state(state["torch_rng"])
        self.iteration = state["iteration"]
        self.pending = list(state["pending"])
        self.evals = list(state["evals"])

    def save(self, path: Path) -> None:
        atomic_torch_save(self.state_dict(), path)

    def load(self, path: Path) -> None:
        self.load_state_dict(load_checkpoint(path))

    def export_policy(self, path: Path) -> Path:
        """The deterministic HL policy as TorchScript (observation normalisation included)."""
        jit = self.alg.get_policy().as_jit()
        scripted = torch.jit.script(jit.to("cpu"))
        path.parent.mkdir(parents=True, exist_ok=True)
        scripted.save(str(path))
        return path
