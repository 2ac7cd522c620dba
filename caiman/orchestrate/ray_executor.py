"""The cluster executor: each RunSpec a Ray task, logging to a shared MLflow tracking server.

Workers resolve nothing from their own working folder: the driver hands them the absolute tracking
URI and work folder, so a local Ray (`num_cpus=2`) and a real cluster behave alike.
"""

from __future__ import annotations

import os

from caiman.orchestrate.sweep import RunState, SweepResult, initial_states, threads_per_worker
from caiman.spec import RunSpec


def _ray_task(spec_json: str, nthread: int, gifs: bool) -> tuple[str, float | None]:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    from caiman.orchestrate.execute import execute

    spec = RunSpec.model_validate_json(spec_json)
    outcome = execute(spec, nthread=nthread, gifs=gifs)
    if outcome.status == "FAILED":
        raise RuntimeError(f"run {spec.hash} failed: {outcome.error}")  # Ray retries exceptions
    return outcome.status, outcome.final_success


def run_ray(
    specs: list[RunSpec],
    address: str | None = None,
    workers: int = 1,
    retries: int = 1,
    gifs: bool = True,
    num_cpus: int | None = None,
) -> SweepResult:
    """Run `specs` as Ray tasks (`num_cpus` each: the cores split over `workers`), with `retries` retries."""
    import ray

    from caiman.orchestrate.execute import workdir_root
    from caiman.track.store import tracking_uri

    states = initial_states(specs)
    env_vars = {
        "MLFLOW_TRACKING_URI": tracking_uri(),
        "CAIMAN_WORKDIR": str(workdir_root().resolve()),
        "CAIMAN_EVAL_GIFS": os.environ.get("CAIMAN_EVAL_GIFS", "1"),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    if not ray.is_initialized():
        kwargs = {"address": address} if address else {"num_cpus": num_cpus or os.cpu_count()}
        ray.init(include_dashboard=False, runtime_env={"env_vars": env_vars}, **kwargs)
    per_run = threads_per_worker(workers) if not address else max(1, num_cpus or 1)
    task = ray.remote(num_cpus=per_run, max_retries=retries, retry_exceptions=True)(_ray_task)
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
                st.status, st.last_success = ray.get(ref)
                st.iteration = st.spec.train.iterations
            except Exception as exc:
                st.status, st.error = "FAILED", str(exc).strip().splitlines()[-1][:500]
    return SweepResult(states)
