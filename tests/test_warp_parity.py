"""WarpPushEnv (MuJoCo Warp, float32, warp's CPU device) against PushEnv (MuJoCo C, float64, mujoco.batch).

Skipped without the `warp` extra (mujoco-warp). Setup: 16 worlds, seed 0, the same commands in both
backends: 10 HL steps (200 physics steps) of a holonomic drive at ~0.9 m/s toward the box, computed from
the C env's state, so that most robots reach their box and push it (slides and corner impacts).

Measured on a loaded 2-core CPU (mujoco-warp 4.0.0, warp-lang 1.20.1, mujoco 4.1.0):
- initial observations: bit-identical, every group and scene (float32 rounding of the same float64 draws);
- after 10 HL steps, this setup: object position max 3.6e-4 m, median 1.0e-6 m; robot max 9.3e-5 m,
  median 7.4e-7 m; yaws max 2.2e-4 rad (the box scenes alike: no wall is reached by 16 worlds in 2 s;
  cart: object 9.5e-6 m, robot 1.6e-5 m, yaw 4.4e-5 rad);
- 64 worlds, seeds 0-2, after 10 HL steps: object max 2.4e-4 to 4.1e-4 m (cart 6.6e-4 to 7.9e-4 m;
  multi_wall, where some boxes reach the first wall, 5.7e-4 to 4.3e-3 m), robot max 2.9e-5 to 3.0e-3 m,
  yaw max 1.4e-4 to 1.2e-2 rad, medians 0.8e-6 to 1.9e-6 m; over 15 HL steps (single_object and
  single_wall, seeds 0-1) the worst world is 1.5 mm (object), 2.1 mm (robot), 5.8e-3 rad off;
- with mujoco_warp's default box-box collision (GJK/EPA multi-contact, not C's mjc_BoxBox) the worst of
  64 worlds was 1.1-3.9 cm off after 10 HL steps: WarpPushEnv switches it (DisableBit.NATIVECCD);
- contact flags per HL step: 100 % agreement everywhere measured (contact in 37-47 % of env-steps).
Tolerances below (this setup): 2 mm max and 1e-5 m median for positions, 5e-3 rad for yaws, >= 99 %
contact agreement. Time: kernels compile once (~37 s cold on the first scene, < 1 s for each further
scene, which reuse them; ~1 s warm from .cache/warp), then ~0.1-0.2 s per HL step of 16 worlds.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

# one xdist worker compiles the kernels once for the whole file (make test runs --dist loadgroup)
pytestmark = pytest.mark.xdist_group("warp")
pytest.importorskip("mujoco_warp")

import warp as wp  # noqa: E402

from caiman.catalog import Catalog  # noqa: E402
from caiman.sim.env import PushEnv  # noqa: E402
from caiman.sim.warp.env import WarpPushEnv  # noqa: E402

N, STEPS, SEED = 16, 10, 0
SCENES = ["single_object", "single_wall", "multi_wall", "single_wall_random_target", "cart"]
POS_MAX, POS_MEDIAN, YAW_MAX, CONTACT_AGREEMENT = 2e-3, 1e-5, 5e-3, 0.99


def toward_box(obs) -> torch.Tensor:
    """Robot-frame commands (vx, vy, wz) driving each robot at its box at 0.9 m/s within the limits,
    turning toward it; non-round values (a servo exactly at its force limit is a float32 tie)."""
    s = obs["state"].double()
    d, yaw = s[:, 3:5] - s[:, 0:2], s[:, 2]
    fx = torch.cos(yaw) * d[:, 0] + torch.sin(yaw) * d[:, 1]
    fy = -torch.sin(yaw) * d[:, 0] + torch.cos(yaw) * d[:, 1]
    scale = torch.minimum(0.93 / fx.abs().clamp(min=1e-9), 0.57 / fy.abs().clamp(min=1e-9))
    scale = torch.minimum(scale, 0.9 / torch.hypot(fx, fy))
    wz = torch.clamp(0.7 * torch.atan2(fy, fx), -1.1, 1.1)
    return torch.stack([fx * scale, fy * scale, wz], dim=1).float()


@pytest.fixture(scope="module", params=SCENES)
def rollout(request):
    """Both backends through the same STEPS commands; compiles the scene's kernels once."""
    task = Catalog().task(request.param)
    w, c = WarpPushEnv(task, N, seed=SEED), PushEnv(task, N, seed=SEED, nthread=1)
    out = {"task": task, "init": (w.get_observations().clone(), c.get_observations().clone()), "steps": []}
    oc = c.get_observations()
    for _ in range(STEPS):
        a = toward_box(oc)
        rw, rc = w.step(a), c.step(a)
        oc = rc[0]
        out["steps"].append((rw, rc))
    return out


def test_interface_and_initial_observations_match_the_c_backend(rollout) -> None:
    (ow, oc), task = rollout["init"], rollout["task"]
    assert set(ow.keys()) == set(oc.keys())
    for key in list(oc.keys()):
        assert ow[key].dtype == torch.float32 and ow[key].shape == oc[key].shape, key
        assert torch.equal(ow[key], oc[key]), key
    (obs, rew, dones, extras), (_, crew, cdones, cextras) = rollout["steps"][0]
    assert rew.dtype == crew.dtype and dones.dtype == cdones.dtype == torch.long
    assert set(extras) == set(cextras) and set(extras["log"]) == set(cextras["log"])
    for key, value in cextras.items():
        if key != "log":
            assert extras[key].dtype == value.dtype and extras[key].shape == value.shape, key
    env = WarpPushEnv(task, 2, seed=SEED)
    ref = PushEnv(task, 2, seed=SEED, nthread=1)
    assert env.obs_dims == ref.obs_dims and env.num_actions == 3 and env.step_dt == ref.step_dt
    assert env.max_episode_length == ref.max_episode_length and env.unwrapped is env
    assert np.allclose(env.object_pose(), ref.object_pose(), rtol=0, atol=1e-6)


def test_positions_stay_within_the_measured_tolerance(rollout) -> None:
    for i, ((ow, *_), (oc, *_)) in enumerate(rollout["steps"]):
        sw, sc = ow["state"].double(), oc["state"].double()
        for cols in ((0, 1), (3, 4)):  # robot, object
            d = torch.linalg.norm(sw[:, cols] - sc[:, cols], dim=1)
            assert d.max() < POS_MAX and d.median() < POS_MEDIAN, (i, cols, d.max(), d.median())
        assert (sw[:, [2, 5]] - sc[:, [2, 5]]).abs().max() < YAW_MAX, i


def test_contact_flags_agree(rollout) -> None:
    w = torch.stack([rw[3]["contact"] for rw, _ in rollout["steps"]])
    c = torch.stack([rc[3]["contact"] for _, rc in rollout["steps"]])
    assert c.float().mean() > 0.3  # the commands do push
    assert (w == c).float().mean() >= CONTACT_AGREEMENT


@pytest.fixture(scope="module")
def task():
    return Catalog().task("single_object")


def test_masked_and_unstable_resets_leave_the_other_worlds_bit_identical(task) -> None:
    ref, env = WarpPushEnv(task, N, seed=1), WarpPushEnv(task, N, seed=1)
    keep = torch.ones(N, dtype=torch.bool)
    for i in range(5):
        a = toward_box(ref.get_observations())
        if i == 1:
            env.episode_length_buf[2] = env.max_episode_length - 1  # world 2 times out at this step
        if i == 3:
            env._qvel[5, 3] = float("nan")  # world 5 blows up
        ro, _, _, _ = ref.step(a)
        eo, _, dones, extras = env.step(a)
        if i == 1:
            keep[2] = False
            assert dones.tolist() == [int(j == 2) for j in range(N)] and extras["time_outs"][2]
            assert wp.to_torch(env.wd.time)[2] == 0.0 and env.episode_length_buf[2] == 0
        if i == 3:
            keep[5] = False
            assert dones.tolist() == [int(j in (5,)) for j in range(N)]
            assert extras["unstable"][5] and not extras["time_outs"][5] and not extras["success"][5]
            assert extras["log"]["env/unstable_resets"] == 1.0 and env.unstable_resets == 1
            assert (
                torch.isfinite(extras["next_state"]).all() and torch.isfinite(extras["final_distance"]).all()
            )
        assert torch.equal(ro["full"][keep], eo["full"][keep])
        for field in ("qpos", "qvel", "qacc_warmstart", "time"):
            assert torch.equal(
                wp.to_torch(getattr(ref.wd, field))[keep], wp.to_torch(getattr(env.wd, field))[keep]
            )
        if i >= 1:
            assert not torch.equal(ro["full"][2], eo["full"][2])
        assert all(torch.isfinite(v).all() for v in eo.values())
    assert not extras["unstable"].any()


def test_randomised_mass_changes_the_dynamics_as_in_c(task) -> None:
    """Two worlds, the same push, object masses 4.6 and 6.4 kg (friction 0.4): the heavier box lags.
    Measured after 1.6 s: C 36.582 mm, warp 36.581 mm (a 1.7e-6 m difference)."""
    gaps = []
    for env in (WarpPushEnv(task, 2, seed=0), PushEnv(task, 2, seed=0, nthread=1)):
        env._apply_object_params(np.arange(2), np.array([4.6, 6.4]), np.array([0.4, 0.4]))
        env.place([0, 1], robot=np.array([0.6, 0.0, 0.0]), obj=np.array([1.31, 0.0, 0.0]))
        for _ in range(8):
            obs = env.step(torch.tensor([[0.87, 0.0, 0.0]] * 2))[0]
        x = obs["state"][:, 3].double()
        gaps.append(float(x[0] - x[1]))
    warp_gap, c_gap = gaps
    assert c_gap > 2e-2 and warp_gap > 2e-2  # the lighter box is ahead
    assert abs(warp_gap - c_gap) < 1e-4


def test_state_dict_resumes_exactly(task) -> None:
    a = WarpPushEnv(task, N, seed=5)
    for _ in range(3):
        a.step(toward_box(a.get_observations()))
    a.episode_length_buf[: N // 2] = (
        a.max_episode_length - 2
    )  # half the worlds reset (and redraw) after resuming
    state = a.state_dict()
    b = WarpPushEnv(task, N, seed=99)  # other masses, frictions and poses until it loads the checkpoint
    b.load_state_dict(state)
    for field in ("body_mass", "dof_frictionloss", "tendon_frictionloss", "dof_invweight0"):
        assert torch.equal(wp.to_torch(getattr(a.wm, field)), wp.to_torch(getattr(b.wm, field))), field
    for _ in range(4):
        act = toward_box(a.get_observations())
        ra, rb = a.step(act), b.step(act)
        assert torch.equal(ra[0]["full"], rb[0]["full"]) and torch.equal(ra[2], rb[2])
        assert torch.equal(ra[3]["next_state"], rb[3]["next_state"])
    assert np.array_equal(a.object_mass, b.object_mass) and (a.episode_length_buf < 4).sum() == N // 2


def test_a_captured_cpu_graph_replays_the_eager_physics_bit_for_bit(task) -> None:
    eager, graph = WarpPushEnv(task, N, seed=2), WarpPushEnv(task, N, seed=2, graph=True)
    assert graph._use_graph and not eager._use_graph
    for i in range(4):
        if i == 2:
            for env in (eager, graph):
                env.episode_length_buf[:3] = env.max_episode_length - 1
        a = toward_box(eager.get_observations())
        re, rg = eager.step(a), graph.step(a)
        assert torch.equal(re[0]["full"], rg[0]["full"]) and torch.equal(re[3]["contact"], rg[3]["contact"])
    assert set(graph._graphs) == {"hl"}


def test_steps_inside_inference_mode_leave_the_env_loadable_outside_it(task) -> None:
    """The trainer steps under torch.inference_mode; a state loaded (or a pose placed) afterwards,
    outside it, must not write into an inference tensor the env kept from a step."""
    env = WarpPushEnv(task, 4, seed=0, graph=True)
    saved = env.state_dict()
    with torch.inference_mode():
        for _ in range(2):
            env.step(torch.zeros(4, 3))
    env.load_state_dict(saved)
    env.place([0], robot=[0.0, 0.0, 0.0])
    assert env.episode_length_buf.tolist() == [0, 0, 0, 0]
