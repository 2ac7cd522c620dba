"""The cluster executor: each RunSpec a Ray task, logging to a shared MLflow tracking server.

Workers resolve nothing from their own working folder: the driver hands them the absolute tracking
URI and work folder, so a local Ray (`num_cpus=2`) and a real cluster behave alike.
"""

from __future__ import annotations

import os
from pathlib import Path

from caiman.orchestrate.sweep import RunState, SweepResult, initial_states, mark_lost
from caiman.spec import RunSpec


def _ray_task(spec_json: str, nthread: int, gifs: bool) -> tuple[str, float | None, str | None]:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    from caiman.orchestrate.execute import execute

    spec = RunSpec.model_validate_json(spec_json)
    outcome = execute(spec, nthread=nthread, gifs=gifs)
    if outcome.status == "FAILED":
        raise RuntimeError(f"run {spec.hash} failed: {outcome.error}")  # Ray retries exceptions
    return outcome.status, outcome.final_success, outcome.error


def absolute_uri(uri: str) -> str:
    """A relative sqlite URI made absolute: workers start in folders of their own."""
    prefix = "sqlite:///"
    if uri.startswith(prefix) and not uri.startswith(prefix + "/"):
        return prefix + str(Path(uri[len(prefix) :]).resolve())
    return uri


def cpus_per_task(workers: int) -> int:
    """The cluster's CPUs split over `workers`, never more than the largest node has (or nothing runs)."""
    import ray

    total = int(ray.cluster_resources().get("CPU", 1))
    largest = max((int(n["Resources"].get("CPU", 0)) for n in ray.nodes() if n.get("Alive")), default=1)
    return max(1, min(total // max(1, workers), largest))


def run_ray(
    specs: list[RunSpec],
    address: str | None = None,
    workers: int = 1,
    retries: int = 1,
    gifs: bool = True,
    num_cpus: int | None = None,
) -> SweepResult:
    """Run `specs` as Ray tasks (the cluster's cores split over `workers`), with `retries` retries.

    Without `address` a local Ray with `num_cpus` CPUs (default: all) is started, unless Ray is
    initialised already.
    """
    import ray

    from caiman.paths import workdir_root
    from caiman.track.store import tracking_uri

    states = initial_states(specs)
    env_vars = {
        "MLFLOW_TRACKING_URI": absolute_uri(tracking_uri()),
        "CAIMAN_WORKDIR": str(workdir_root().resolve()),
        "CAIMAN_EVAL_GIFS": os.environ.get("CAIMAN_EVAL_GIFS", "1"),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    if not ray.is_initialized():
        kwargs = {"address": address} if address else {"num_cpus": num_cpus or os.cpu_count()}
        ray.init(include_dashboard=False, **kwargs)
    per_run = cpus_per_task(workers)
    # The environment goes with each task, so a Ray initialised by the caller gets it too.
    task = ray.remote(
        num_cpus=per_run,
        max_retries=retries,
        retry_exceptions=True,
        runtime_env={"env_vars": env_vars},
    )(_ray_task)
    pending: dict = {}
    for st in states:
        if st.status == "PENDING":
            st.status = "RUNNING"
            pending[task.remote(st.spec.model_dump_json(), per_run, gifs)] = st
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=5.0)
        for ref in ready:
            st: RunState = pending.pop(ref)
            try:
                st.status, st.last_success, st.error = ray.get(ref)
                if st.status != "BUSY":
                    st.iteration = st.spec.train.iterations
            except Exception as exc:
                st.status, st.error = "FAILED", str(exc).strip().splitlines()[-1][:500]
                lost = mark_lost(st.spec, st.error)
                if lost == "FINISHED":  # a worker lost after finishing its run
                    st.status, st.error = "FINISHED", None
                elif lost == "KILLED":  # a stop signal ended it: the run says so itself
                    st.status = "KILLED"
    return SweepResult(states)
