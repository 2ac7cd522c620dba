"""Go2 model: published parameters, PD servos, standing under PD, robustness to pushes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from caiman.sim.robots import go2


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return go2.go2_model()


def tilt(qpos: np.ndarray) -> float:
    """max(|roll|, |pitch|) of the base (rad)."""
    w, x, y, z = qpos[3:7]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    return float(max(abs(roll), abs(pitch)))


def standing(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    return data


def simulate(model: mujoco.MjModel, data: mujoco.MjData, seconds: float) -> np.ndarray:
    """Step for `seconds`; the base height at every step."""
    n = round(seconds / model.opt.timestep)
    z = np.empty(n)
    for i in range(n):
        mujoco.mj_step(model, data)
        z[i] = data.qpos[2]
    return z


def test_compiles_with_settings(model: mujoco.MjModel) -> None:
    assert (model.nq, model.nv, model.nu) == (19, 18, 12)
    assert model.opt.timestep == go2.PHYSICS_DT == 0.005
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert round(go2.CONTROL_DT / go2.PHYSICS_DT) == 4
    names = [model.joint(j).name for j in range(1, model.njnt)]
    assert names == list(go2.JOINT_NAMES)
    assert [model.actuator(a).name for a in range(model.nu)] == list(go2.ACTUATOR_NAMES)
    assert list(model.actuator_trnid[:, 0]) == list(range(1, 13))  # actuator i drives joint i + 1


def test_masses_as_published(model: mujoco.MjModel) -> None:
    base = model.body(go2.BASE_BODY).id
    assert model.body_subtreemass[base] == pytest.approx(15.2, abs=0.05)
    assert model.body_mass[base] == pytest.approx(6.921)
    for leg in go2.LEGS:
        assert model.body(f"{leg}_hip").mass[0] == pytest.approx(0.678)
        assert model.body(f"{leg}_thigh").mass[0] == pytest.approx(1.152)
        assert model.body(f"{leg}_calf").mass[0] == pytest.approx(0.241, abs=1e-3)
    assert np.all(model.body_inertia[1:] > 0)


def test_kinematics_as_published(model: mujoco.MjModel) -> None:
    for leg in go2.LEGS:
        sx, sy = (1 if leg[0] == "F" else -1), (1 if leg[1] == "L" else -1)
        assert model.body(f"{leg}_hip").pos == pytest.approx([sx * 0.1934, sy * 0.0465, 0])
        assert model.body(f"{leg}_thigh").pos == pytest.approx([0, sy * 0.0955, 0])
        assert model.body(f"{leg}_calf").pos == pytest.approx([0, 0, -0.213])
        assert model.geom(f"{leg}_foot").pos == pytest.approx([0, 0, -0.213])


def test_joint_ranges_and_force_limits(model: mujoco.MjModel) -> None:
    for leg in go2.LEGS:
        thigh = (-1.5708, 3.4907) if leg[0] == "F" else (-0.5236, 4.5379)
        expected = {"hip": (-1.0472, 1.0472), "thigh": thigh, "calf": (-2.7227, -0.83776)}
        for part, rng in expected.items():
            jnt = model.joint(f"{leg}_{part}_joint")
            act = model.actuator(f"{leg}_{part}")
            assert jnt.limited[0] and jnt.range == pytest.approx(rng)
            assert act.ctrlrange == pytest.approx(rng)
            tau = 45.43 if part == "calf" else 23.7
            assert act.forcerange == pytest.approx([-tau, tau])
    assert model.actuator_gainprm[:, 0] == pytest.approx(go2.KP)
    assert model.actuator_biasprm[:, 1] == pytest.approx(-go2.KP)
    assert model.actuator_biasprm[:, 2] == pytest.approx(-go2.KD)


def test_collision_geometry(model: mujoco.MjModel) -> None:
    colliding = {
        model.geom(g).name for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]
    }
    assert colliding == {"floor", go2.TRUNK_GEOM, *go2.FOOT_GEOMS}
    for name in go2.FOOT_GEOMS:
        foot = model.geom(name)
        assert foot.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert foot.size[0] == pytest.approx(0.022)
    assert model.geom(go2.TRUNK_GEOM).type[0] == mujoco.mjtGeom.mjGEOM_BOX
    assert model.geom("floor").friction[0] == pytest.approx(1.0)


def test_standing_pose_touches_the_ground(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    data.qpos[:] = go2.standing_qpos(x=1.0, y=-2.0, yaw=0.5)
    mujoco.mj_forward(model, data)
    feet_z = [data.geom(name).xpos[2] for name in go2.FOOT_GEOMS]
    assert feet_z == pytest.approx([go2.FOOT_RADIUS] * 4, abs=1e-6)
    assert data.qpos[:2] == pytest.approx([1.0, -2.0])


def test_pd_holds_the_standing_pose(model: mujoco.MjModel) -> None:
    data = standing(model)
    z = simulate(model, data, 8.0)
    settled = z[round(3.0 / model.opt.timestep)]
    assert settled == pytest.approx(go2.standing_height(), abs=0.01)
    assert np.abs(z[round(3.0 / model.opt.timestep) :] - settled).max() < 0.002
    assert tilt(data.qpos) < 0.05
    assert np.abs(data.qpos[:2]).max() < 0.01  # no drift in the plane
    assert data.qpos[7:] == pytest.approx(go2.standing_joints(), abs=0.02)
    touching = {model.geom(g).name for c in data.contact[: data.ncon] for g in c.geom}
    assert touching == {"floor", *go2.FOOT_GEOMS}


def test_bare_standing_angles_sag(model: mujoco.MjModel) -> None:
    """At Isaac Lab's gains the unmodified standing angles do not carry the robot (documented)."""
    data = standing(model)
    data.ctrl[:] = go2.standing_joints()
    simulate(model, data, 3.0)
    assert data.qpos[2] < go2.standing_height() - 0.05


def push(model: mujoco.MjModel, wrench: list[float]) -> mujoco.MjData:
    """Stand 0.5 s, push the base with `wrench` (world frame) for 0.2 s, then let go for 3 s."""
    data = standing(model)
    simulate(model, data, 0.5)
    data.xfrc_applied[model.body(go2.BASE_BODY).id] = wrench
    simulate(model, data, 0.2)
    data.xfrc_applied[:] = 0
    simulate(model, data, 3.0)
    return data


def test_small_push_is_absorbed(model: mujoco.MjModel) -> None:
    data = push(model, [15.0, 10.0, 0.0, 0.0, 0.0, 2.0])
    assert data.qpos[2] == pytest.approx(go2.standing_height(), abs=0.01)
    assert tilt(data.qpos) < 0.05


def test_big_push_does_not_explode(model: mujoco.MjModel) -> None:
    data = push(model, [60.0, 40.0, 0.0, 0.0, 0.0, 5.0])  # knocks the robot over
    assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
    assert np.abs(data.qvel).max() < 1.0  # come to rest
    assert data.qpos[2] > 0.0


def test_random_targets_stay_finite(model: mujoco.MjModel) -> None:
    rng = np.random.default_rng(0)
    data = standing(model)
    lo, hi = model.actuator_ctrlrange.T
    per = round(go2.CONTROL_DT / model.opt.timestep)
    for _ in range(100):
        data.ctrl[:] = rng.uniform(lo, hi)
        for _ in range(per):
            mujoco.mj_step(model, data)
    assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
    assert np.abs(data.actuator_force).max() <= 45.43 + 1e-9
