"""`caiman bench train` and `caiman bench cai` on real training iterations (tiny sizes)."""

from __future__ import annotations

import json

import pytest

from caiman.bench.train import PHASES, bench_cai, bench_train

SMALL_EVAL = {"train.eval_episodes": 16, "train.eval_num_envs": 16, "train.dynamics.warmup_transitions": 256}


def test_bench_train_shares_cover_the_iteration() -> None:
    res = bench_train([16], iterations=2, warmup=1, sets=SMALL_EVAL, nthread=1)
    r = res["16"]
    assert sum(r[f"{p}_share"] for p in PHASES) == pytest.approx(1.0)
    assert all(r[f"{p}_share"] >= 0 for p in PHASES)
    assert sum(r[f"{p}_s"] for p in PHASES) == pytest.approx(r["s_per_iteration"])
    # CAIMAN spends time in each phase; the dynamics model trains in the timed iterations
    assert all(r[f"{p}_s"] > 0 for p in PHASES)
    # one evaluation (run once, timed) amortised over the paper's 100 iterations between evaluations
    assert r["eval_share"] > 0 and r["eval_run_s"] / 100 == pytest.approx(r["eval_s"])


def test_bench_cai_always_includes_dynamics_training() -> None:
    """At 64 envs one iteration adds 640 transitions, below the 2048 the dynamics model waits for:
    the warm-up runs until it trains, so the CAI share measures the same thing at any size."""
    res = bench_cai(num_envs=64, iterations=1, nthread=1)
    assert res["dynamics_train_s"] > 0 and 0 < res["cai_share"] < 1
    assert res["dynamics_trained"] is True and "note" not in res


def test_bench_cai_says_why_the_dynamics_model_cannot_train(capsys) -> None:
    """A replay buffer smaller than the warm-up never trains: one iteration, a note, on stderr too."""
    sets = {"train.dynamics.buffer_size": 100, "train.dynamics.warmup_transitions": 256}
    res = bench_cai(num_envs=8, iterations=1, nthread=1, sets=sets)
    assert res["dynamics_trained"] is False and "exceeds the replay buffer (100)" in res["note"]
    assert res["note"] in capsys.readouterr().err


def test_cli_bench_train_json(cli) -> None:
    args = ["bench", "train", "--num-envs", "8", "--iterations", "1", "--warmup", "0", "--json"]
    for key, value in SMALL_EVAL.items():
        args += ["--set", f"{key}={value}"]
    res = cli(*args)
    assert res.code == 0, res.err
    data = json.loads(res.out)["8"]
    assert {"s_per_iteration", "cai_share", "physics_share", "ppo_share", "eval_share"} <= set(data)
    bad = cli("bench", "train", "--num-envs", "0")
    assert bad.code == 2 and "--num-envs" in bad.err
