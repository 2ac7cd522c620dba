"""One on-policy loop for both trainers (the HL pusher, caiman.learn.trainer; the LL velocity tracker,
caiman.lowlevel.train): rollout, PPO update, metric buffering, atomic checkpoints, exact resume, export.

A subclass builds `env`, `alg` (rsl-rl PPO) and `obs`, and fills in the hooks: what one env step does
around PPO (`_rollout_start`, `_env_step`, `_record`), what a fresh run does first (`_start`), what happens before and
after each iteration (`_before_iteration`: fault injection; `_after_iteration`: evaluation), what the
update adds (`_after_update`), and the extra state of its checkpoint (`_extra_state`).

Metrics are buffered and handed to the sink at each checkpoint together with the checkpoint itself,
so a run killed between checkpoints resumes from the last one and replays the lost iterations
bit-identically: no gaps and no repeated steps. The checkpoint keys are the ones both trainers wrote
before they shared this loop, so their old checkpoints still resume.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import torch
from rsl_rl.algorithms import PPO

from caiman.learn.checkpoint import atomic_torch_save, atomic_write, load_checkpoint


class ResumeGapError(RuntimeError):
    """A checkpoint's unflushed metric rows do not continue the sink's stored ones."""


class MetricSink(Protocol):
    """Where a run's results go: metric rows and checkpoints (caiman.track.run.RunTracker)."""

    def last_step(self) -> int:
        """The highest iteration whose metrics are already stored (-1 if none)."""

    def log_metrics(self, rows: list[tuple[int, dict[str, float]]]) -> None:
        """Store metric rows (iteration, {name: value}) with increasing iterations."""

    def log_checkpoint(self, path: Path, iteration: int) -> None:
        """A checkpoint has been written."""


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


class OnPolicyLoop:
    """The loop; see the module docstring. Subclasses set the attributes below in their __init__."""

    env: Any
    alg: PPO
    obs: Any
    sink: MetricSink | None
    progress: Callable[[int, dict[str, float]], None] | None
    workdir: Path
    spec_hash: str
    kind: str  # "run" or "low-level run", for the checkpoint-ownership error
    iterations: int
    checkpoint_interval: int
    steps_per_iteration: int

    def _init_loop(self) -> None:
        self.iteration = 0  # iterations completed
        self.pending: list[tuple[int, dict[str, float]]] = []  # metrics not yet handed to the sink

    @property
    def checkpoint_path(self) -> Path:
        return self.workdir / "checkpoint.pt"

    # ------------------------------------------------------------------ hooks

    def _start(self) -> None:
        """A fresh run, before its first iteration."""

    def _before_iteration(self) -> None:
        """Before each iteration's rollout."""

    def _after_iteration(self) -> None:
        """After an iteration's metrics are buffered, before progress and the checkpoint."""

    def _rollout_start(self) -> None:
        """The start of `_iteration` (per-iteration counters; benchmarks call `_iteration` alone)."""

    def _env_step(self, actions: torch.Tensor) -> tuple[Any, torch.Tensor, torch.Tensor, dict, Any]:
        """Step the env: (observations, rewards, dones, extras for PPO, anything `_record` needs)."""
        raise NotImplementedError

    def _record(self, step: Any, sums: dict[str, float]) -> None:
        """After PPO has seen the step: per-step bookkeeping and metric sums."""
        raise NotImplementedError

    def _metrics(self, sums: dict[str, float], steps: int) -> dict[str, float]:
        """The iteration's metrics from the summed per-step ones (before loss/ and policy/)."""
        raise NotImplementedError

    def _after_update(self, metrics: dict[str, float]) -> None:
        """After the PPO update (the HL trainer trains its dynamics model here)."""

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        pass

    # ------------------------------------------------------------------ loop

    def _resume_or_start(self) -> None:
        if self.checkpoint_path.exists():
            self.load(self.checkpoint_path)
            self._check_no_gap()
            self._flush()
        elif self.iteration == 0:
            self._start()

    def _run_loop(self) -> dict[str, float]:
        """Resume or start, then iterate to `iterations`; the last iteration's metrics ({} if none ran)."""
        self._resume_or_start()
        self.alg.train_mode()
        metrics: dict[str, float] = {}
        while self.iteration < self.iterations:
            self._before_iteration()
            metrics = self._iteration()
            self.iteration += 1
            self.pending.append((self.iteration, metrics))
            self._after_iteration()
            if self.progress:
                self.progress(self.iteration, metrics)
            if self.iteration % self.checkpoint_interval == 0 or self.iteration == self.iterations:
                self.save(self.checkpoint_path)
                self._flush()
        return metrics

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

    def _iteration(self) -> dict[str, float]:
        steps = self.steps_per_iteration
        sums: dict[str, float] = defaultdict(float)
        policy_s = 0.0
        self._rollout_start()
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(steps):
                tp = time.perf_counter()
                actions = self.alg.act(self.obs)
                policy_s += time.perf_counter() - tp
                obs, rewards, dones, extras, step = self._env_step(actions)
                tp = time.perf_counter()
                self.alg.process_env_step(obs, rewards, dones, extras)
                policy_s += time.perf_counter() - tp
                self.obs = obs
                self._record(step, sums)
            tp = time.perf_counter()
            self.alg.compute_returns(self.obs)
            policy_s += time.perf_counter() - tp
        collect_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        losses = self.alg.update()
        learn_s = time.perf_counter() - t1
        metrics = self._metrics(sums, steps)
        metrics.update({f"loss/{k}": float(v) for k, v in losses.items()})
        self._after_update(metrics)
        metrics["policy/action_std"] = float(self.alg.get_policy().output_std.detach().mean())
        metrics["policy/learning_rate"] = float(self.alg.learning_rate)
        total_s = time.perf_counter() - t0
        metrics["perf/collect_s"] = collect_s
        metrics["perf/policy_s"] = policy_s
        metrics["perf/learn_s"] = learn_s
        metrics["perf/steps_per_s"] = self.env.num_envs * steps / total_s
        return metrics

    def _flush(self) -> None:
        flush_to_sink(self.sink, self.pending, self.checkpoint_path, self.iteration)

    # ------------------------------------------------------------------ policy

    def export_policy(self, path: str | Path) -> Path:
        """The deterministic policy as TorchScript (observation normalisation included), atomically."""
        scripted = torch.jit.script(self.alg.get_policy().as_jit().to("cpu"))
        return atomic_write(Path(path), lambda tmp: scripted.save(str(tmp)))

    # ------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically: models, optimisers, RNGs, env, pending metrics.

        On a GPU the policy samples from the CUDA generators, so their states are kept too
        ("cuda_rng", only then: CPU checkpoints keep their keys)."""
        state = {
            "iteration": self.iteration,
            "spec_hash": self.spec_hash,
            "alg": self.alg.save(),
            "learning_rate": self.alg.learning_rate,
            "env": self.env.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "pending": list(self.pending),
            **self._extra_state(),
        }
        if torch.cuda.is_available() and torch.cuda.is_initialized():
            state["cuda_rng"] = torch.cuda.get_rng_state_all()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["spec_hash"] != self.spec_hash:
            raise ValueError(f"checkpoint belongs to {self.kind} {state['spec_hash']}, not {self.spec_hash}")
        self._load_extra_state(state)
        self.alg.load(state["alg"], None, strict=True)
        self.alg.learning_rate = state["learning_rate"]
        self.env.load_state_dict(state["env"])
        self.obs = self.env.get_observations()  # the env state holds the current observations
        torch.set_rng_state(state["torch_rng"])
        if "cuda_rng" in state and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        self.iteration = int(state["iteration"])
        self.pending = list(state["pending"])

    def save(self, path: Path) -> None:
        atomic_torch_save(self.state_dict(), path)

    def load(self, path: Path) -> None:
        self.load_state_dict(load_checkpoint(path))
