"""The Go2 low level on MuJoCo Warp (caiman.sim.warp.lowlevel.WarpGo2) against the C backend's
(caiman.sim.lowlevel.go2), both walking under the committed LL policy (reports/lowlevel-go2/).

Skipped without the `warp` extra. Setup: 8 worlds of single_object with the Go2, seed 0, the parity
test's drive toward the box (tests/test_warp_parity.py: toward_box) for 10 HL steps (100 LL steps,
400 physics steps): the robots walk to their boxes and push them.

Measured on the 2-core CPU (mujoco-warp 4.0.0, warp-lang 1.20.1, mujoco 4.1.0), 2026-12-18: after 5 /
10 / 15 HL steps the robot position is at most 8.9e-7 / 3.1e-6 / 5.5e-5 m off (median 1e-7 to 1e-6 m),
the box 0 / 2.7e-6 / 4.6e-5 m, yaws 3.7e-5 rad; contact flags agree on every env-step (contact in
52 %); no falls on either backend; after 10 HL steps the policy observation (velocities included)
is at most 1.2e-4 off, the "full" one (joint velocities included) 1.7e-3. Tolerances: the planar
parity test's (2 mm, 1e-5 m median, 5e-3 rad, 99 % contact agreement), and 1e-3 / 2e-2 for the
policy / full observations (a velocity in the wrong frame is off by ~0.1-1).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.xdist_group("warp")  # the warp files share one xdist worker's kernels
pytest.importorskip("mujoco_warp")

from caiman.catalog import Catalog  # noqa: E402
from caiman.orchestrate.lowlevel_policy import POLICY_ENV, lowlevel_policy_for  # noqa: E402
from caiman.sim import go2_velocity_terms as llterms  # noqa: E402
from caiman.sim.env import PushEnv  # noqa: E402
from caiman.sim.warp import lowlevel as wll  # noqa: E402
from caiman.sim.warp.env import WarpPushEnv  # noqa: E402

from .test_warp_parity import CONTACT_AGREEMENT, POS_MAX, POS_MEDIAN, YAW_MAX, toward_box  # noqa: E402

SHIPPED = Path(__file__).parents[1] / "reports" / "lowlevel-go2" / "policy.pt"
N, STEPS = 8, 10


@pytest.fixture(scope="module")
def go2():
    """The Go2 task and its loaded LL policy (the committed one)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(POLICY_ENV, str(SHIPPED))
        task = Catalog().task("single_object").model_copy(update={"robot": "go2"})
        yield task, lowlevel_policy_for(task)


def test_the_go2_walks_and_pushes_on_warp_as_on_c(go2, one_torch_thread) -> None:
    task, policy = go2
    w = WarpPushEnv(task, N, seed=0, graph=True, lowlevel_policy=policy)
    c = PushEnv(task, N, seed=0, nthread=1, lowlevel_policy=policy)
    assert w.cfg["lowlevel"] == "go2" and w.cfg["lowlevel_policy"] == c.cfg["lowlevel_policy"]
    oc = c.get_observations()
    for key in ("policy", "state", "full"):
        assert torch.allclose(w.get_observations()[key], oc[key], atol=1e-6), key
    agree, contacts = [], []
    for _ in range(STEPS):
        a = toward_box(oc)
        ow, _, dw, ew = w.step(a)
        oc, _, dc, ec = c.step(a)
        assert ew["log"]["env/falls"] == ec["log"]["env/falls"] == 0.0
        assert not dw.any() and not dc.any()
        agree.append(float((ew["contact"] == ec["contact"]).float().mean()))
        contacts.append(float(ec["contact"].float().mean()))
    d = (ow["state"].double() - oc["state"].double()).abs()
    pos = torch.cat([d[:, 0:2], d[:, 3:5]], dim=1)
    assert float(pos.max()) <= POS_MAX and float(pos.median()) <= POS_MEDIAN, pos
    assert float(d[:, [2, 5]].max()) <= YAW_MAX
    assert min(agree) >= CONTACT_AGREEMENT and np.mean(contacts) > 0.2  # the robots do push their boxes
    assert ow["full"].shape == oc["full"].shape == (N, w.obs_dims["full"])
    assert torch.allclose(ow["policy"], oc["policy"], atol=1e-3, rtol=0)
    assert torch.allclose(ow["full"], oc["full"], atol=2e-2, rtol=0)


def test_a_go2_warp_env_resumes_exactly_and_a_fall_resets_only_that_world(go2, one_torch_thread) -> None:
    task, policy = go2
    cmd = torch.tensor([[0.5, 0.1, 0.2]] * 4)
    a = WarpPushEnv(task, 4, seed=3, graph=True, lowlevel_policy=policy)
    for _ in range(2):
        a.step(cmd)
    saved = a.state_dict()
    assert saved["lowlevel"]["action"].abs().sum() > 0  # the previous LL action travels with it
    after = [a.step(cmd)[0]["full"].clone() for _ in range(2)]
    b = WarpPushEnv(task, 4, seed=99, graph=True, lowlevel_policy=policy)
    b.load_state_dict(saved)
    assert b.episode_length_buf.tolist() == [2, 2, 2, 2]  # the saved state, not the live one
    for want in after:
        assert torch.equal(b.step(cmd)[0]["full"], want)

    # world 1 on its back: the LL's termination (tilt) fires, the world is reset, the others walk on
    q = b.lowlevel._q.start
    b._qpos[1, q + 3 : q + 7] = torch.tensor([0.0, 1.0, 0.0, 0.0])
    _, _, dones, extras = b.step(cmd)
    assert extras["log"]["env/falls"] == 1.0 and extras["unstable"].tolist() == [False, True, False, False]
    assert dones.tolist() == [0, 1, 0, 0] and b.episode_length_buf.tolist() == [5, 0, 5, 5]
    upright = b._qpos[1, q + 3 : q + 7]  # reset standing: a yaw-only quaternion, no previous action
    assert float(upright[1:3].abs().max()) == 0.0 and not b.lowlevel.action[1].any()
    assert b.lowlevel.action[0].any()


def test_the_go2_graphs_replay_the_eager_physics_bit_for_bit(go2, one_torch_thread) -> None:
    task, policy = go2
    cmd = torch.tensor([[0.5, 0.1, 0.2]] * 2)
    eager = WarpPushEnv(task, 2, seed=5, graph=False, lowlevel_policy=policy)
    graph = WarpPushEnv(task, 2, seed=5, graph=True, lowlevel_policy=policy)
    for _ in range(2):
        assert torch.equal(eager.step(cmd)[0]["full"], graph.step(cmd)[0]["full"])
    assert set(graph._graphs) == {"ll"} and not eager._graphs


def test_the_torch_terms_equal_the_numpy_terms(go2) -> None:
    """llterms' observation, joint targets and fall test give on torch tensors (WarpGo2's inputs)
    what they give on numpy arrays (the C backend's and the LL trainer's)."""
    spec = go2[1].spec
    rng = np.random.default_rng(0)
    n = 64
    quat = rng.normal(size=(n, 4))
    qpos = np.concatenate([rng.normal(size=(n, 3)), quat, rng.normal(size=(n, 12))], axis=1)
    qvel, cmd, act = rng.normal(size=(n, 18)), rng.normal(size=(n, 3)), rng.normal(size=(n, 12))
    stand = rng.normal(size=12)
    t = torch.from_numpy
    rot = llterms.quat_to_matrix(qpos[:, 3:7])
    trot = llterms.quat_to_matrix(t(qpos[:, 3:7]))
    np.testing.assert_allclose(trot.numpy(), rot, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        llterms.policy_observation(t(qpos), t(qvel), t(cmd), t(act), t(stand), trot).numpy(),
        llterms.policy_observation(qpos, qvel, cmd, act, stand, rot),
        rtol=0,
        atol=1e-15,
    )
    raw = 3 * rng.normal(size=(n, 12))
    raw[5, 3] = np.nan
    nominal = rng.normal(size=12)
    a_np, targets_np = llterms.joint_targets(llterms.zero_nonfinite(raw)[0], nominal, spec.control)
    a_t, targets_t = llterms.joint_targets(llterms.zero_nonfinite(t(raw))[0], t(nominal), spec.control)
    assert np.array_equal(a_t.numpy(), a_np) and np.array_equal(targets_t.numpy(), targets_np)
    height, trunk = rng.uniform(0.0, 0.4, n), rng.uniform(size=n) < 0.2
    fell = llterms.falls(spec.termination, trot, t(height), t(trunk)).numpy()
    assert np.array_equal(fell, llterms.falls(spec.termination, rot, height, trunk)) and 0 < fell.sum() < n


def test_a_go2_run_on_warp_resolves_and_make_env_builds_it(go2, catalog) -> None:
    """`--set task.robot=go2 --set train.backend=warp` is a valid run (it was refused before the Go2
    ran on warp), and make_env hands the run's LL policy to the warp env."""
    from caiman.orchestrate.expand import resolve_single
    from caiman.sim.backend import make_env

    task, policy = go2
    spec = resolve_single(
        catalog, "single_object", "caiman", 0, "smoke", {"task.robot": "go2", "train.backend": "warp"}
    )
    env = make_env(spec.task, 2, seed=0, backend=spec.train.backend, lowlevel_policy=policy)
    assert isinstance(env, WarpPushEnv) and isinstance(env.lowlevel, wll.WarpGo2)
    assert env.nstep == 40 and env.lowlevel.nsub * env.lowlevel.nll == 40  # 10 LL steps of 4 substeps
