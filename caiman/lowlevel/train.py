"""PPO (rsl-rl) on the Go2 velocity-tracking env: metrics, atomic checkpoints, resume, export, MLflow.

`train_lowlevel(spec, workdir)` runs (or resumes from `workdir/checkpoint.pt`) to
`spec.train.iterations`, writes `workdir/policy.pt` (TorchScript: observation normalisation and the
actor's mean, (N, 48) policy observations -> (N, 12) actions) and, if `eval_episodes` > 0, evaluates
it. One iteration is `steps_per_iteration` control steps of every env, then the PPO update.

Metrics per iteration: reward/<term> and reward/total (mean per step), tracking/rms_{vx,vy,wz}
(RMS of command - measured over the iteration's steps, stochastic actions), train/fall_per_step,
episode/length_s and episode/fall_rate (episodes that ended in the iteration), loss/*, policy/*,
perf/*. They are buffered and handed to the sink with each checkpoint (as caiman.learn.trainer
does), so a run killed between checkpoints resumes from the last one and replays the lost
iterations bit-identically: the env, PPO and RNG states are all in the checkpoint. The run's
identity is `spec.hash`, which leaves out the iteration count: a finished run can be extended by
asking for more iterations.

`MlflowLowLevelSink` keeps one MLflow run per spec hash (metrics, checkpoints, the policy);
`register_lowlevel` makes the policy a version of `spec.model_name` with the alias `seed<k>`:
`lowlevel-<robot>` for the default profile, `lowlevel-<robot>-<profile>` for another (e.g.
`lowlevel-go2-smoke`), so that a smoke policy never becomes the `lowlevel-go2` a Go2 HL run loads.
MLflow reserves `latest`: `caiman.track.registry.resolve_lowlevel(robot, profile=...)` picks the newest
version for it.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import torch
from rsl_rl.algorithms import PPO

from caiman.learn.trainer import atomic_torch_save, flush_to_sink, load_checkpoint, ppo_runner_config
from caiman.lowlevel.evaluate import AXES, LowLevelEval, evaluate_lowlevel
from caiman.lowlevel_spec import LowLevelSpec
from caiman.paths import workdir_root
from caiman.sim.go2_velocity import Go2VelocityEnv

HASH_TAG = "caiman.lowlevel.hash"
DEFAULT_EXPERIMENT = "lowlevel"


class LowLevelSink(Protocol):
    """Where a low-level run's results go (caiman.learn.trainer.MetricSink's first three methods)."""

    def last_step(self) -> int:
        """The highest iteration whose metrics are already stored (-1 if none)."""

    def log_metrics(self, rows: list[tuple[int, dict[str, float]]]) -> None:
        """Store metric rows (iteration, {name: value}) with increasing iterations."""

    def log_checkpoint(self, path: Path, iteration: int) -> None:
        """A checkpoint has been written."""


@dataclass
class LowLevelResult:
    iterations: int
    wall_s: float
    final: dict[str, float]  # the last iteration's metrics
    checkpoint: Path
    policy: Path
    evaluation: LowLevelEval | None = None


def rsl_config(spec: LowLevelSpec) -> dict[str, Any]:
    """rsl-rl 5.x config: actor on "policy" (48), critic on "critic" (56), both normalised."""
    distribution = {
        "class_name": "GaussianDistribution",
        "init_std": spec.train.ppo.init_noise_std,
        "std_type": "scalar",
    }
    return ppo_runner_config(spec.train, {"actor": ["policy"], "critic": ["critic"]}, distribution)


class LowLevelTrainer:
    """Trains one LowLevelSpec in `workdir`; `train()` resumes from `workdir/checkpoint.pt` if present."""

    def __init__(
        self,
        spec: LowLevelSpec,
        workdir: str | Path,
        sink: LowLevelSink | None = None,
        progress: Callable[[int, dict[str, float]], None] | None = None,
        nthread: int | None = None,
    ):
        self.spec = spec
        self.workdir = Path(workdir)
        self.sink = sink
        self.progress = progress
        self.nthread = nthread or spec.train.nthread or os.cpu_count() or 1
        torch.set_num_threads(self.nthread)
        torch.manual_seed(spec.seed)
        self.env = Go2VelocityEnv(spec, spec.train.num_envs, spec.seed, self.nthread)
        self.obs = self.env.get_observations()
        with contextlib.redirect_stdout(io.StringIO()):  # construct_algorithm prints the models
            self.alg: PPO = PPO.construct_algorithm(self.obs, self.env, rsl_config(spec), "cpu")
        self.iteration = 0
        self.pending: list[tuple[int, dict[str, float]]] = []

    @property
    def checkpoint_path(self) -> Path:
        return self.workdir / "checkpoint.pt"

    @property
    def policy_path(self) -> Path:
        return self.workdir / "policy.pt"

    # ------------------------------------------------------------------ loop

    def train(self) -> LowLevelResult:
        start = time.perf_counter()
        t = self.spec.train
        self.workdir.mkdir(parents=True, exist_ok=True)
        (self.workdir / "spec.json").write_text(json.dumps(self.spec.model_dump(mode="json"), indent=2))
        if self.checkpoint_path.exists():
            self.load(self.checkpoint_path)
            self._flush()
        elif self.iteration == 0 and t.random_episode_start:
            g = torch.Generator().manual_seed(self.spec.seed)
            length = int(self.env.max_episode_length)
            self.env.episode_length_buf[:] = torch.randint(0, length, (self.env.num_envs,), generator=g)
        self.alg.train_mode()
        metrics: dict[str, float] = {}
        while self.iteration < t.iterations:
            metrics = self._iteration()
            self.iteration += 1
            self.pending.append((self.iteration, metrics))
            if self.progress:
                self.progress(self.iteration, metrics)
            if self.iteration % t.checkpoint_interval == 0 or self.iteration == t.iterations:
                self.save(self.checkpoint_path)
                self._flush()
        self.export_policy(self.policy_path)
        evaluation = None
        if t.eval_episodes:
            evaluation = evaluate_lowlevel(
                load_policy_module(self.policy_path),
                self.spec,
                t.eval_episodes,
                self.spec.timing.episode_s,
                num_envs=min(t.eval_episodes, t.num_envs),
                nthread=self.nthread,
            )
        return LowLevelResult(
            self.iteration,
            time.perf_counter() - start,
            metrics,
            self.checkpoint_path,
            self.policy_path,
            evaluation,
        )

    def _iteration(self) -> dict[str, float]:
        steps = self.spec.train.steps_per_iteration
        sums: dict[str, float] = defaultdict(float)
        sq_err = torch.zeros(3)
        finished = falls = 0
        length_sum = 0.0
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(steps):
                actions = self.alg.act(self.obs)
                obs, rewards, dones, extras = self.env.step(actions)
                self.alg.process_env_step(obs, rewards, dones, extras)
                self.obs = obs
                sums["reward/total"] += rewards.mean().item()
                for name, value in extras["reward_terms"].items():
                    sums[f"reward/{name}"] += value.mean().item()
                sq_err += extras["tracking_error"].square().mean(dim=0)
                sums["train/fall_per_step"] += extras["fell"].float().mean().item()
                sums["env/unstable_resets"] += extras["unstable"].float().sum().item()
                done = dones.bool()
                if done.any():
                    finished += int(done.sum())
                    falls += int(extras["fell"][done].sum())
                    length_sum += float(extras["episode_length"][done].sum())
            self.alg.compute_returns(self.obs)
        collect_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        losses = self.alg.update()
        learn_s = time.perf_counter() - t1
        metrics = {k: v / steps for k, v in sums.items() if k != "env/unstable_resets"}
        metrics["env/unstable_resets"] = sums["env/unstable_resets"]
        for axis, v in zip(AXES, (sq_err / steps).sqrt().tolist(), strict=True):
            metrics[f"tracking/rms_{axis}"] = v
        if finished:
            metrics["episode/length_s"] = length_sum / finished * self.env.dt
            metrics["episode/fall_rate"] = falls / finished
        metrics.update({f"loss/{k}": float(v) for k, v in losses.items()})
        metrics["policy/action_std"] = float(self.alg.get_policy().output_std.detach().mean())
        metrics["policy/learning_rate"] = float(self.alg.learning_rate)
        total = time.perf_counter() - t0
        metrics["perf/collect_s"] = collect_s
        metrics["perf/learn_s"] = learn_s
        metrics["perf/steps_per_s"] = self.env.num_envs * steps / total
        return metrics

    def _flush(self) -> None:
        flush_to_sink(self.sink, self.pending, self.checkpoint_path, self.iteration)

    # ------------------------------------------------------------------ policy

    def policy_fn(self) -> Callable[[torch.Tensor], torch.Tensor]:
        """The deterministic policy (the actor's mean) on (N, 48) policy observations."""
        actor = self.alg.get_policy()

        def act(obs: torch.Tensor) -> torch.Tensor:
            with torch.inference_mode():
                return actor({"policy": obs})

        return act

    def export_policy(self, path: str | Path) -> Path:
        """The deterministic policy as TorchScript (observation normalisation included), atomically."""
        path = Path(path)
        scripted = torch.jit.script(self.alg.get_policy().as_jit().to("cpu"))
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        try:
            scripted.save(str(tmp))
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        return path

    # ------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration,
            "spec_hash": self.spec.hash,
            "alg": self.alg.save(),
            "learning_rate": self.alg.learning_rate,
            "env": self.env.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "pending": list(self.pending),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["spec_hash"] != self.spec.hash:
            raise ValueError(
                f"checkpoint belongs to low-level run {state['spec_hash']}, not {self.spec.hash}"
            )
        self.alg.load(state["alg"], None, strict=True)
        self.alg.learning_rate = state["learning_rate"]
        self.env.load_state_dict(state["env"])
        self.obs = self.env.get_observations()
        torch.set_rng_state(state["torch_rng"])
        self.iteration = int(state["iteration"])
        self.pending = list(state["pending"])

    def save(self, path: Path) -> None:
        atomic_torch_save(self.state_dict(), path)

    def load(self, path: Path) -> None:
        self.load_state_dict(load_checkpoint(path))


def load_policy_module(path: str | Path) -> torch.jit.ScriptModule:
    return torch.jit.load(str(path), map_location="cpu")


def default_workdir(spec: LowLevelSpec) -> Path:
    """Local scratch of a low-level run: `CAIMAN_WORKDIR` (else `.caiman/runs`) / lowlevel-<robot>-<hash>
    (the hash alone names the run, whatever its profile: a run keeps its checkpoint across versions)."""
    return workdir_root() / f"lowlevel-{spec.robot}-{spec.hash}"


def train_lowlevel(
    spec: LowLevelSpec,
    workdir: str | Path,
    sink: LowLevelSink | None = None,
    progress: Callable[[int, dict[str, float]], None] | None = None,
    nthread: int | None = None,
) -> LowLevelResult:
    """Train (or resume) `spec` in `workdir`; see the module docstring. With an MlflowLowLevelSink, the
    policy is uploaded and registered at the end."""
    trainer = LowLevelTrainer(spec, workdir, sink, progress, nthread)
    result = trainer.train()
    finish = getattr(sink, "finish", None)
    if finish is not None:
        finish(result)
    return result


# --------------------------------------------------------------------------- MLflow


def _run_tracker_base():
    from caiman.track.run import RunTracker

    return RunTracker


class MlflowLowLevelSink:
    """One MLflow run per low-level spec hash: params, metrics (at checkpoints), checkpoints, the policy.

    Metric rows and checkpoints are written as caiman.track.run.RunTracker writes them (whole rows
    closed by a progress marker, the latest checkpoint under `checkpoints/`).
    """

    def __init__(self, spec: LowLevelSpec, run_id: str):
        from caiman.track.store import client

        self.spec = spec
        self.run_id = run_id
        self.client = client()

    @classmethod
    def open(cls, spec: LowLevelSpec, experiment: str = DEFAULT_EXPERIMENT) -> MlflowLowLevelSink:
        """Find this spec's run in `experiment` (resume) or create it with params, tags and the spec."""
        from mlflow.entities import Param

        from caiman.track import provenance
        from caiman.track.run import flatten
        from caiman.track.store import client, ensure_experiment, retry_locked

        exp_id = ensure_experiment(experiment)
        c = client()
        runs = retry_locked(c.search_runs)(
            [exp_id],
            filter_string=f"tags.`{HASH_TAG}` = '{spec.hash}'",
            order_by=["attributes.start_time ASC"],
        )
        if runs:
            retry_locked(c.update_run)(runs[0].info.run_id, status="RUNNING")
            return cls(spec, runs[0].info.run_id)
        tags = {
            HASH_TAG: spec.hash,
            "caiman.robot": spec.robot,
            "caiman.seed": str(spec.seed),
            "caiman.profile": spec.profile,
            **provenance.provenance_tags(),
        }
        run = retry_locked(c.create_run)(exp_id, run_name=f"{spec.model_name}-s{spec.seed}", tags=tags)
        sink = cls(spec, run.info.run_id)
        params = [Param(k, v) for k, v in flatten(spec.model_dump(mode="json")).items()]
        for i in range(0, len(params), 100):
            retry_locked(c.log_batch)(sink.run_id, params=params[i : i + 100])
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "spec.json"
            path.write_text(json.dumps(spec.model_dump(mode="json"), indent=2, sort_keys=True))
            retry_locked(c.log_artifact)(sink.run_id, str(path))
        return sink

    def last_step(self) -> int:
        return _run_tracker_base().last_step(self)  # type: ignore[arg-type]

    def log_metrics(self, rows: list[tuple[int, dict[str, float]]]) -> None:
        _run_tracker_base().log_metrics(self, rows)  # type: ignore[arg-type]

    def log_checkpoint(self, path: Path, iteration: int) -> None:
        _run_tracker_base().log_checkpoint(self, path, iteration)  # type: ignore[arg-type]

    def finish(self, result: LowLevelResult) -> str:
        """Upload the policy and the evaluation, register `spec.model_name`, mark FINISHED; the version."""
        from mlflow.entities import Metric

        from caiman.track.store import retry_locked

        retry_locked(self.client.log_artifact)(self.run_id, str(result.policy), "policy")
        if result.evaluation is not None:
            now = int(time.time() * 1000)
            rows = [
                Metric(k, float(v), now, result.iterations)
                for k, v in result.evaluation.metrics().items()
                if math.isfinite(v)
            ]
            retry_locked(self.client.log_batch)(self.run_id, metrics=rows)
        version = register_lowlevel(self.client, self.run_id, self.spec)
        retry_locked(self.client.set_terminated)(self.run_id, "FINISHED")
        return version

    def fail(self, reason: str) -> None:
        from caiman.track.store import retry_locked

        retry_locked(self.client.set_tag)(self.run_id, "caiman.error", reason[:5000])
        retry_locked(self.client.set_terminated)(self.run_id, "FAILED")


def register_lowlevel(c, run_id: str, spec: LowLevelSpec) -> str:
    """A version of `spec.model_name` (`lowlevel-<robot>`, or `lowlevel-<robot>-<profile>` for a
    non-default profile) from the run's `policy/` artifacts (one per run); alias `seed<k>`, tags
    `caiman.hash`, `caiman.seed` and `caiman.profile`."""
    from caiman.track.registry import register_version

    return register_version(
        c,
        run_id,
        spec.model_name,
        "policy",
        {"caiman.hash": spec.hash, "caiman.seed": str(spec.seed), "caiman.profile": spec.profile},
        spec.seed,
        f"CAIMAN low-level velocity-tracking policy for {spec.robot} (TorchScript)",
    )
