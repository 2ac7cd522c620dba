"""Evaluation, rendering and the benchmark, on real scenes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from caiman.bench.env import KEYS, bench_env, format_bench
from caiman.catalog import Catalog
from caiman.sim.evaluate import evaluate
from caiman.sim.render import render_rollout, render_task
from caiman.sim.scripted import ScriptedPusher


def still(obs) -> torch.Tensor:
    return torch.zeros(obs["policy"].shape[0], 3)


def test_evaluate_counts_episodes_and_is_deterministic() -> None:
    task = Catalog().task("single_object")
    a = evaluate(task, ScriptedPusher(task), episodes=12, num_envs=8, seed=0)
    b = evaluate(task, ScriptedPusher(task), episodes=12, num_envs=8, seed=0)
    assert a.final_distances.shape == (12,)
    assert np.array_equal(a.final_distances, b.final_distances) and a.success_rate == b.success_rate
    assert a.success_rate >= 0.75  # the scripted pusher solves open ground
    assert a.success_rate == np.mean(a.final_distances < task.success_threshold)
    idle = evaluate(task, still, episodes=4, num_envs=4, seed=0)
    assert idle.success_rate == 0.0
    assert np.all((idle.final_distances > 2.2) & (idle.final_distances < 2.8))  # the box never moved


def test_scripted_pusher_detours_the_wall() -> None:
    """Pushing straight at the target jams the box on the wall; the path round the wall's end gets
    it there, on single_wall and on multi_wall's two walls (the layout rule of the task YAMLs)."""
    task = Catalog().task("single_wall")
    detour = evaluate(task, ScriptedPusher(task), episodes=32, num_envs=32, seed=0, nthread=1)
    straight = ScriptedPusher(task.model_copy(update={"walls": []}))  # blind to the wall
    jammed = evaluate(task, straight, episodes=32, num_envs=32, seed=0, nthread=1)
    assert detour.success_rate >= 0.5
    assert jammed.success_rate == 0.0 and np.all(jammed.final_distances > 1.0)
    first = ScriptedPusher(task).subgoal(np.array([[1.5, 0.2]]), np.array([[4.5, 0.0]]))[0]
    wall = task.walls[0]
    assert abs(first[1]) > 0.5 * wall.length and first[0] < wall.x  # sideways first, past an end
    multi = Catalog().task("multi_wall")
    both = evaluate(multi, ScriptedPusher(multi), episodes=16, num_envs=16, seed=0, nthread=1)
    assert both.success_rate >= 0.9


def test_render_task_and_rollout(tmp_path) -> None:
    task = Catalog().task("single_wall")
    img = render_task(task, tmp_path / "scene.png", width=320, height=200)
    assert (tmp_path / "scene.png").exists() and img.shape == (200, 320, 3)
    r, g, b = (img[..., i].astype(int) for i in range(3))
    assert ((r > 200) & (g > 170) & (b < 80)).sum() > 5  # the yellow target is in view
    pusher = ScriptedPusher(task)
    frames = render_rollout(task, pusher, tmp_path / "roll.gif", seed=0, width=160, height=100, steps=3)
    assert len(frames) == 4 and not np.array_equal(frames[0], frames[-1])
    with Image.open(tmp_path / "roll.gif") as gif:
        assert gif.n_frames >= 2


def test_bench_rates_are_consistent_and_show_the_batching_gain() -> None:
    """The ratios are the quotients of the rates; raw physics bounds the env (which does more work
    per step); the env gains on both raw physics and a per-env loop as the batch grows, also with
    the env on one thread like the loop (the batching alone)."""
    res = bench_env([1, 64], seconds=0.1, repeats=3, nthread=2)
    assert set(res) == {"1", "64"} and all(set(r) == set(KEYS) for r in res.values())
    for r in res.values():
        assert r["env_over_raw"] == pytest.approx(r["env_hl_steps_per_s"] / r["raw_hl_steps_per_s"])
        assert r["env_over_naive"] == pytest.approx(r["env_hl_steps_per_s"] / r["naive_hl_steps_per_s"])
        same = r["env_1thread_hl_steps_per_s"] / r["naive_hl_steps_per_s"]
        assert r["env_over_naive_same_threads"] == pytest.approx(same) and r["nthread"] == 2
        assert r["env_over_raw"] < 1.3  # the env adds observations, rewards, resets on top of raw
    # the env's per-call overhead is amortised over the batch (measured: 0.27 -> 0.90 of raw, 0.36 ->
    # 1.07 of naive, from 1 to 64 envs on 2 cores, x3; a test running beside this one (make test runs
    # two at a time) has cut it to x1.4; without batching it would be ~x1)
    gain = 1.25
    assert res["64"]["env_over_raw"] > gain * res["1"]["env_over_raw"]
    assert res["64"]["env_over_naive"] > gain * res["1"]["env_over_naive"]
    assert res["64"]["env_over_naive_same_threads"] > gain * res["1"]["env_over_naive_same_threads"]
    table = format_bench(res).splitlines()
    assert table[0].split()[:2] == ["envs", "env"] and [line.split()[0] for line in table[1:3]] == ["1", "64"]
    assert "env1/naive is batching alone" in table[-1]
    one = bench_env([4], seconds=0.05, repeats=1, nthread=1)["4"]  # one thread: env and env1 are one run
    assert one["env_1thread_hl_steps_per_s"] == one["env_hl_steps_per_s"] and one["nthread"] == 1


@pytest.mark.parametrize("name", ["single_wall", "multi_wall", "single_wall_random_target"])
def test_render_task_draws_every_wall(name: str, tmp_path) -> None:
    """Each wall of the task changes the picture: removing it (and only it) changes enough pixels,
    so no wall is outside the camera's frame or hidden."""
    task = Catalog().task(name)
    assert task.walls, f"{name} has no walls"
    full = render_task(task, tmp_path / "full.png", width=240, height=150).astype(int)
    for k in range(len(task.walls)):
        others = [w for i, w in enumerate(task.walls) if i != k]
        without = render_task(task.model_copy(update={"walls": others}), tmp_path / f"w{k}.png", 240, 150)
        changed = (np.abs(full - without.astype(int)).sum(axis=2) > 30).sum()
        assert changed > 40, f"{name}: wall {k} ({task.walls[k]}) changes only {changed} pixels"
