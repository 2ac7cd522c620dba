"""A CAIMAN training on the MuJoCo Warp backend (train.backend warp, warp's CPU device) end to end
through `caiman run`: FINISHED in MLflow like any run, under a hash of its own; bad backend/device
input is one line, exit 2, no run; `train.backend: mujoco` written out keeps the old hash.

Skipped without the `warp` extra (mujoco-warp).
"""

from __future__ import annotations

from pathlib import Path

import pytest

# one xdist worker compiles the kernels once for the whole file (make test runs --dist loadgroup)
pytestmark = pytest.mark.xdist_group("warp")
pytest.importorskip("mujoco_warp")

import torch  # noqa: E402

from caiman.catalog import Catalog  # noqa: E402
from caiman.orchestrate.expand import resolve_single  # noqa: E402

from .tracking import use_store  # noqa: E402

# the smoke profile, shrunk: 4 iterations of 8 envs, evaluations at 0, 2 and 4 of 8 episodes
SMALL = [
    "--set",
    "train.iterations=4",
    "--set",
    "train.num_envs=8",
    "--set",
    "train.eval_interval=2",
    "--set",
    "train.eval_episodes=8",
    "--set",
    "train.eval_num_envs=8",
    "--set",
    "train.checkpoint_interval=2",
]
RUN = ["run", "--task", "single_object", "--method", "caiman", "--profile", "smoke", "--no-gifs", *SMALL]


def _all_runs() -> list:
    from caiman.track.store import client

    c = client()
    ids = [e.experiment_id for e in c.search_experiments()]
    return c.search_runs(ids) if ids else []


@pytest.fixture
def store(tmp_path: Path, monkeypatch) -> Path:
    use_store(tmp_path, monkeypatch)
    return tmp_path


def test_a_caiman_run_on_warp_finishes_in_mlflow(cli, store: Path, monkeypatch) -> None:
    import caiman.sim.warp.env as warp_env
    from caiman.track.run import HASH_TAG

    built: list[int] = []  # num_envs of every WarpPushEnv: the training env and each evaluation's
    init = warp_env.WarpPushEnv.__init__

    def counted(self, task, num_envs, *args, **kwargs):
        built.append(num_envs)
        init(self, task, num_envs, *args, **kwargs)

    monkeypatch.setattr(warp_env.WarpPushEnv, "__init__", counted)
    res = cli(*RUN, "--set", "train.backend=warp")
    assert res.code == 0, (res.out, res.err)
    assert built == [8] * 4  # training, then evaluations at iterations 0, 2 and 4
    runs = _all_runs()
    assert len(runs) == 1
    run = runs[0]
    assert run.info.status == "FINISHED"
    assert "reward/total" in run.data.metrics and "eval/success_rate" in run.data.metrics
    assert run.data.params["train.backend"] == "warp"
    assert run.data.params["train.device"] == "cpu"

    sets = {"train.iterations": 4, "train.num_envs": 8, "train.eval_interval": 2}
    catalog = Catalog.from_env()
    warp = resolve_single(catalog, "single_object", "caiman", 0, "smoke", {**sets, "train.backend": "warp"})
    mujoco = resolve_single(catalog, "single_object", "caiman", 0, "smoke", sets)
    assert warp.hash != mujoco.hash
    full = {
        **sets,
        "train.backend": "warp",
        "train.eval_episodes": 8,
        "train.eval_num_envs": 8,
        "train.checkpoint_interval": 2,
    }
    logged = resolve_single(catalog, "single_object", "caiman", 0, "smoke", full)
    assert run.data.tags[HASH_TAG] == logged.hash


@pytest.mark.parametrize(
    "sets, needles",
    [
        (["train.device=cuda"], ["train.device", "cuda needs backend warp"]),
        (["train.backend=warp", "train.device=cuda"], ["train.device", "cuda needs a CUDA GPU"]),
    ],
    ids=["cuda-mujoco", "cuda-no-gpu"],
)
def test_bad_backend_or_device_is_one_line_and_no_run(cli, store: Path, sets, needles) -> None:
    if "cuda needs a CUDA GPU" in needles and torch.cuda.is_available():
        pytest.skip("a CUDA GPU is visible")
    before = len(_all_runs())
    argv = ["run", "--task", "single_object", "--method", "caiman", "--profile", "smoke"]
    for s in sets:
        argv += ["--set", s]
    res = cli(*argv)
    assert res.code == 2, (res.out, res.err)
    lines = res.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.err, res.err
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    assert len(_all_runs()) == before


def test_backend_mujoco_written_out_keeps_the_hash(catalog: Catalog) -> None:
    plain = resolve_single(catalog, "single_object", "caiman", 0, "smoke")
    explicit = resolve_single(
        catalog, "single_object", "caiman", 0, "smoke", {"train.backend": "mujoco", "train.device": "cpu"}
    )
    assert explicit.hash == plain.hash
    assert explicit.train.backend == "mujoco"


def test_a_warp_run_resumes_bit_identically(tmp_path: Path, catalog: Catalog) -> None:
    """The trainer's checkpoint holds WarpPushEnv.state_dict: 1 + 1 iterations log what 2 do."""
    from caiman.learn.trainer import Trainer

    from .test_trainer import Interrupt, ListSink, _strip

    sets = {"train.iterations": 2, "train.num_envs": 8, "train.eval_interval": 2, "train.eval_episodes": 8}
    spec = resolve_single(
        catalog,
        "single_object",
        "caiman",
        0,
        "smoke",
        {**sets, "train.eval_num_envs": 8, "train.checkpoint_interval": 1, "train.backend": "warp"},
    )
    full = ListSink()
    Trainer(spec, tmp_path / "a", sink=full, nthread=1).train()

    def stop_after_two(it, metrics):
        if it == 2:
            raise Interrupt

    cut = ListSink()
    with pytest.raises(Interrupt):
        Trainer(spec, tmp_path / "b", sink=cut, nthread=1, progress=stop_after_two).train()
    assert cut.checkpoints == [1]
    Trainer(spec, tmp_path / "b", sink=cut, nthread=1).train()
    assert [it for it, _ in cut.rows] == [it for it, _ in full.rows] == list(range(0, 3))
    assert _strip(cut.rows) == _strip(full.rows)


def test_the_paper_gpu_profile_is_the_paper_budget_at_4096_envs_on_cuda(catalog: Catalog) -> None:
    """paper-gpu changes the env count, the backend and the device; everything else is `paper`'s."""
    gpu = resolve_single(catalog, "single_wall", "caiman", 0, "paper-gpu")
    paper = resolve_single(catalog, "single_wall", "caiman", 0, "paper")
    assert (gpu.train.num_envs, gpu.train.backend, gpu.train.device) == (4096, "warp", "cuda")
    assert gpu.train.eval_num_envs == 800 and gpu.train.eval_episodes == paper.train.eval_episodes == 800
    same = gpu.train.model_copy(
        update={
            "num_envs": paper.train.num_envs,
            "eval_num_envs": paper.train.eval_num_envs,
            "backend": "mujoco",
            "device": "cpu",
        }
    )
    assert same == paper.train and gpu.task == paper.task and gpu.method == paper.method
    for task in ("multi_wall", "single_wall_random_target", "single_object"):  # the arena too (E10)
        a, b = (resolve_single(catalog, task, "caiman", 0, p) for p in ("paper-gpu", "paper"))
        assert a.task == b.task


def test_a_paper_gpu_sweep_without_a_gpu_is_one_line_and_no_run(cli, store: Path) -> None:
    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is visible")
    res = cli("sweep", "paper-fig4", "--profile", "paper-gpu", "--no-gifs")
    assert res.code == 2, (res.out, res.err)
    lines = res.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.err, res.err
    assert "train.device" in lines[0] and "cuda needs a CUDA GPU" in lines[0], lines[0]
    assert _all_runs() == [] and not list(store.glob("**/checkpoint*"))


def test_bench_env_warp_reports_the_warp_env_beside_the_c_env(cli) -> None:
    import json

    from caiman.bench.env_warp import WARP_KEYS, bench_env_warp

    res = bench_env_warp([8], Catalog().task("single_object"), seconds=0.05, repeats=1, nthread=1)["8"]
    assert set(res) == set(WARP_KEYS)
    assert res["env_hl_steps_per_s"] > 0 and res["raw_hl_steps_per_s"] > 0 and res["c_env_hl_steps_per_s"] > 0
    assert res["env_over_raw"] == pytest.approx(res["env_hl_steps_per_s"] / res["raw_hl_steps_per_s"])
    assert res["warp_over_c"] == pytest.approx(res["env_hl_steps_per_s"] / res["c_env_hl_steps_per_s"])
    out = cli("bench", "env", "--backend", "warp", "--num-envs", "4", "--json")
    assert out.code == 0, out.err
    assert set(json.loads(out.out)["4"]) == set(WARP_KEYS)
    bad = cli("bench", "env", "--backend", "mujoco", "--device", "cuda")
    assert bad.code == 2 and len(bad.err.strip().splitlines()) == 1, bad.err
    assert "--device" in bad.err
