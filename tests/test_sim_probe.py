"""`caiman probe task`: scripted and random-direction pushers on real scenes, no learning."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from caiman.catalog import Catalog
from caiman.sim import scene
from caiman.sim.env import PushEnv
from caiman.sim.probe import (
    RandomDirectionPusher,
    episode_outcomes,
    probe_arena,
    probe_task,
    release_distance,
)
from caiman.spec import TaskSpec


def test_random_direction_pusher_pushes_in_changing_directions() -> None:
    task = Catalog().task("single_object")
    env = PushEnv(task, 8, seed=0, nthread=1)
    pusher = RandomDirectionPusher(task, 8, seed=1)
    obs, contact, angles = env.get_observations(), 0.0, []
    start = env.object_pose()[:, :2].copy()
    with torch.inference_mode():
        for _ in range(60):
            angles.append(pusher.angle.copy())
            obs, _, _, extras = env.step(pusher(obs))
            contact += float(extras["contact"].float().mean())
    changed = (np.diff(np.stack(angles), axis=0) != 0).any(axis=0)
    assert changed.all()  # every env got a new direction within 60 steps (redrawn every 2-6 s)
    assert contact / 60 > 0.2  # it does push
    moved = np.linalg.norm(env.object_pose()[:, :2] - start, axis=1)
    assert (moved > 0.5).mean() >= 0.5


def test_probe_separates_solvable_from_blocked_and_counts_steps_at_target() -> None:
    wall = Catalog().task("single_wall")
    probe = probe_task(wall, rel_error=1.0, batch=32, max_episodes=64)
    assert probe.straight_success == 0.0  # the wall blocks the direct push
    assert probe.scripted_success > 0.0  # the detour gets round it
    free = probe_task(Catalog().task("single_object"), rel_error=0.3, batch=64, max_episodes=256)
    assert free.scripted_success >= 0.9 and free.straight_success is None
    assert 0 < free.discovery_rate < 0.2
    assert free.discovery.rel_error <= 0.3 or free.discovery.episodes == 256


def test_episode_outcomes_share_matches_a_policy_that_sits_on_the_target() -> None:
    """An object placed within eps_s of its target and left alone: every step is at the target."""
    task = Catalog().task("single_object")
    on_target = task.model_copy(
        update={"object_init": task.object_init.model_copy(update={"x": (4.5, 4.5), "y": (0.0, 0.0)})}
    )
    on_target = on_target.model_copy(
        update={"target": on_target.target.model_copy(update={"xy": (4.5, 0.0)})}
    )
    success, share = episode_outcomes(on_target, lambda n: lambda obs: torch.zeros(n, 3), 4, 4, seed=0)
    assert success.tolist() == [1.0] * 4 and share.tolist() == [1.0] * 4


def test_cli_probe_json_has_the_keys(cli) -> None:
    res = cli("probe", "task", "single_object", "--json", "--batch", "16", "--max-episodes", "16")
    assert res.code == 0, res.err
    data = json.loads(res.out)
    assert {"scripted_success", "discovery_rate", "straight_success", "release_distance"} <= set(data)
    assert data["release_distance"] < data["success_threshold"] == 0.3
    bad = cli("probe", "task", "single_object", "--set", "method.sigma=0.1")
    assert bad.code == 2 and "task.* overrides only" in bad.err


def test_release_distance_is_the_longest_coast_over_the_randomisation() -> None:
    """A box launched at 1 m/s stops after v^2 / (2 mu g), longest at the lowest friction of its
    range; the cart rolls v^2 / (2 rho g); both are read against the success threshold."""
    box = Catalog().task("single_object")
    mu_low = min(box.randomization.object_friction)
    v = box.command_limits.vx
    assert release_distance(box, 1) == pytest.approx(v**2 / (2 * mu_low * scene.GRAVITY), rel=0.05)
    cart = Catalog().task("cart")
    assert release_distance(cart, 1) <= cart.success_threshold  # the coasting rule, as committed
    rolling = cart.model_copy(update={"object": cart.object.model_copy(update={"rolling_friction": 0.03})})
    assert release_distance(rolling, 1) == pytest.approx(v**2 / (2 * 0.03 * scene.GRAVITY), rel=0.1)


def test_arena_probe_holds_the_scripted_path_with_the_spare_on_every_side() -> None:
    task = Catalog().task("multi_wall")
    probe = probe_arena(task, spare=1.3, episodes=16, seed=0, nthread=1)
    assert probe.episodes >= 16
    # the path runs from the spawn area past the walls' lower ends to the target (5.4, 0)
    assert probe.path_x[0] <= 1.7 and probe.path_x[1] >= 5.4
    assert probe.path_y[0] < -1.2  # the pusher passes below the second wall's end (y = -1.2)
    assert probe.arena_x[0] <= probe.path_x[0] - 1.3 and probe.arena_x[1] >= probe.path_x[1] + 1.3
    assert probe.arena_y[0] <= probe.path_y[0] - 1.3 and probe.arena_y[1] >= probe.path_y[1] + 1.3
    assert probe.arena_y[0] == -probe.arena_y[1]  # mirror routes round a wall stay inside
    assert all(v / 0.5 == round(v / 0.5) for v in (*probe.arena_x, *probe.arena_y))
    arena = TaskSpec.model_validate({**task.model_dump(), "arena": {"x": probe.arena_x, "y": probe.arena_y}})
    assert arena.arena is not None  # the result is a valid task.arena


def test_cli_probe_arena_prints_an_override(cli) -> None:
    res = cli("probe", "arena", "single_wall", "--episodes", "8", "--json")
    assert res.code == 0, res.err
    data = json.loads(res.out)
    assert set(data) >= {"path_x", "path_y", "arena_x", "arena_y", "spare", "episodes"}
    bad = cli("probe", "arena", "nope")
    assert bad.code == 2 and "nope" in bad.err
