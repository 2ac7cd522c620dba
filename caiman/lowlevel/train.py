"""PPO (rsl-rl) on the Go2 velocity-tracking env: metrics, atomic checkpoints, resume, export, MLflow.

`train_lowlevel(spec, workdir)` runs (or resumes from `workdir/checkpoint.pt`) to
`spec.train.iterations`, writes `workdir/policy.pt` (TorchScript: observation normalisation and the
actor's mean, (N, 48) policy observations -> (N, 12) actions) and, if `eval_episodes` > 0, evaluates
it. One iteration is `steps_per_iteration` control steps of every env, then the PPO update.

Metrics per iteration: reward/<term> and reward/total (mean per step), tracking/rms_{vx,vy,wz}
(RMS of command - measured over the iteration's steps, stochastic actions), train/fall_per_step,
episode/length_s and episode/fall_rate (episodes that ended in the iteration), loss/*, policy/*,
perf/*. Faults (caiman.faults, CAIMAN_FAULT) are injected as in HL runs. The loop is caiman.learn.loop's, the HL trainer's too: metrics are buffered and handed to
the sink with each checkpoint, so a run killed between checkpoints resumes from the last one and
replays the lost iterations bit-identically (the env, PPO and RNG states are all in the checkpoint). The run's
identity is `spec.hash`, which leaves out the iteration count: a finished run can be extended by
asking for more iterations.

`MlflowLowLevelSink` keeps one MLflow run per spec hash (metrics, checkpoints, the policy);
`register_lowlevel` makes the policy a version of `spec.model_name` with the alias `seed<k>`:
`lowlevel-<robot>` for the default profile, `lowlevel-<robot>-<profile>` for another (e.g.
`lowlevel-go2-smoke`), so that a smoke policy never becomes the `lowlevel-go2` a Go2 HL run loads.
MLflow reserves `latest`: `caiman.track.models.resolve_lowlevel(robot, profile=...)` picks the newest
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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from rsl_rl.algorithms import PPO

from caiman import faults
from caiman.learn.loop import MetricSink, OnPolicyLoop
from caiman.learn.trainer import ppo_runner_config
from caiman.lowlevel.evaluate import AXES, LowLevelEval, evaluate_lowlevel
from caiman.paths import workdir_root
from caiman.sim.go2_velocity import Go2VelocityEnv
from caiman.spec.lowlevel import LowLevelSpec
from caiman.track.run import RunWriter

HASH_TAG = "caiman.lowlevel.hash"
DEFAULT_EXPERIMENT = "lowlevel"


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


class LowLevelTrainer(OnPolicyLoop):
    """Trains one LowLevelSpec in `workdir`; `train()` resumes from `workdir/checkpoint.pt` if present."""

    kind = "low-level run"

    def __init__(
        self,
        spec: LowLevelSpec,
        workdir: str | Path,
        sink: MetricSink | None = None,
        progress: Callable[[int, dict[str, float]], None] | None = None,
        nthread: int | None = None,
    ):
        self.spec = spec
        self.workdir = Path(workdir)
        self.sink = sink
        self.progress = progress
        self.spec_hash = spec.hash
        self.iterations = spec.train.iterations
        self.checkpoint_interval = spec.train.checkpoint_interval
        self.steps_per_iteration = spec.train.steps_per_iteration
        self.nthread = nthread or spec.train.nthread or os.cpu_count() or 1
        torch.set_num_threads(self.nthread)
        torch.manual_seed(spec.seed)
        self.env = Go2VelocityEnv(spec, spec.train.num_envs, spec.seed, self.nthread)
        self.obs = self.env.get_observations()
        with contextlib.redirect_stdout(io.StringIO()):  # construct_algorithm prints the models
            self.alg: PPO = PPO.construct_algorithm(self.obs, self.env, rsl_config(spec), "cpu")
        self._init_loop()

    @property
    def policy_path(self) -> Path:
        return self.workdir / "policy.pt"

    # ------------------------------------------------------------------ loop hooks

    def train(self) -> LowLevelResult:
        start = time.perf_counter()
        t = self.spec.train
        self.workdir.mkdir(parents=True, exist_ok=True)
        (self.workdir / "spec.json").write_text(json.dumps(self.spec.model_dump(mode="json"), indent=2))
        metrics = self._run_loop()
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

    def _start(self) -> None:
        if self.spec.train.random_episode_start:
            g = torch.Generator().manual_seed(self.spec.seed)
            length = int(self.env.max_episode_length)
            self.env.episode_length_buf[:] = torch.randint(0, length, (self.env.num_envs,), generator=g)

    def _before_iteration(self) -> None:
        faults.inject(self.spec, self.iteration, self.env)

    def _rollout_start(self) -> None:
        self._sq_err = torch.zeros(3)  # summed squared tracking error per axis, as float32

    def _env_step(self, actions: torch.Tensor):
        obs, rewards, dones, extras = self.env.step(actions)
        return obs, rewards, dones, extras, (rewards, dones, extras)

    def _record(self, step, sums: dict[str, float]) -> None:
        rewards, dones, extras = step
        sums["reward/total"] += rewards.mean().item()
        for name, value in extras["reward_terms"].items():
            sums[f"reward/{name}"] += value.mean().item()
        self._sq_err += extras["tracking_error"].square().mean(dim=0)
        sums["train/fall_per_step"] += extras["fell"].float().mean().item()
        sums["env/unstable_resets"] += extras["unstable"].float().sum().item()
        done = dones.bool()
        if done.any():
            sums["_finished"] += int(done.sum())
            sums["_falls"] += int(extras["fell"][done].sum())
            sums["_length"] += float(extras["episode_length"][done].sum())

    def _metrics(self, sums: dict[str, float], steps: int) -> dict[str, float]:
        skip = ("_", "env/unstable_resets")
        metrics = {k: v / steps for k, v in sums.items() if not k.startswith(skip)}
        metrics["env/unstable_resets"] = sums["env/unstable_resets"]
        for axis, v in zip(AXES, (self._sq_err / steps).sqrt().tolist(), strict=True):
            metrics[f"tracking/rms_{axis}"] = v
        if sums["_finished"]:
            metrics["episode/length_s"] = sums["_length"] / sums["_finished"] * self.env.dt
            metrics["episode/fall_rate"] = sums["_falls"] / sums["_finished"]
        return metrics

    # ------------------------------------------------------------------ policy

    def policy_fn(self) -> Callable[[torch.Tensor], torch.Tensor]:
        """The deterministic policy (the actor's mean) on (N, 48) policy observations."""
        actor = self.alg.get_policy()

        def act(obs: torch.Tensor) -> torch.Tensor:
            with torch.inference_mode():
                return actor({"policy": obs})

        return act


def load_policy_module(path: str | Path) -> torch.jit.ScriptModule:
    return torch.jit.load(str(path), map_location="cpu")


def default_workdir(spec: LowLevelSpec) -> Path:
    """Local scratch of a low-level run: `CAIMAN_WORKDIR` (else `.caiman/runs`) / lowlevel-<robot>-<hash>
    (the hash alone names the run, whatever its profile: a run keeps its checkpoint across versions)."""
    return workdir_root() / f"lowlevel-{spec.robot}-{spec.hash}"


def train_lowlevel(
    spec: LowLevelSpec,
    workdir: str | Path,
    sink: MetricSink | None = None,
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


class MlflowLowLevelSink(RunWriter):
    """One MLflow run per low-level spec hash: params, metrics (at checkpoints), checkpoints, the policy
    (metric rows, checkpoints and the FAILED or KILLED mark written by RunWriter, as for HL runs)."""

    def __init__(self, spec: LowLevelSpec, run_id: str):
        super().__init__(run_id)
        self.spec = spec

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


def register_lowlevel(c, run_id: str, spec: LowLevelSpec) -> str:
    """A version of `spec.model_name` (`lowlevel-<robot>`, or `lowlevel-<robot>-<profile>` for a
    non-default profile) from the run's `policy/` artifacts (one per run); alias `seed<k>`, tags
    `caiman.hash`, `caiman.seed` and `caiman.profile`."""
    from caiman.track.models import register_version

    return register_version(
        c,
        run_id,
        spec.model_name,
        "policy",
        {"caiman.hash": spec.hash, "caiman.seed": str(spec.seed), "caiman.profile": spec.profile},
        spec.seed,
        f"CAIMAN low-level velocity-tracking policy for {spec.robot} (TorchScript)",
    )
