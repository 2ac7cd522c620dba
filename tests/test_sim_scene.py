"""Scene builder: every task compiles, the object stays planar and off the floor, markers are visual only, the
box's friction rows (isotropic by default, the legacy axis-aligned square on request)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from caiman.catalog import Catalog
from caiman.sim import scene
from caiman.sim.robots import planar

TASKS = Catalog().names("tasks")


@pytest.mark.parametrize("name", TASKS)
def test_every_task_compiles(name: str) -> None:
    task = Catalog().task(name)
    xml = scene.build_mjcf(task)
    model = scene.build_model(task)
    assert "<mujoco" in xml
    assert model.opt.timestep == pytest.approx(task.physics_dt)
    # planar robot and object: 3 + 3 dofs, world pose = qpos
    assert model.nq == model.nv == 6
    for j in (*planar.JOINTS, *scene.OBJECT_JOINTS):
        jid = model.joint(j).id
        assert np.allclose(model.body_pos[model.jnt_bodyid[jid]][:2], 0.0)
    walls = [g for g in range(model.ngeom) if model.geom(g).name.startswith("wall")]
    assert len(walls) == len(task.walls)
    assert model.nu == 3 + (len(scene.CART_DAMPERS) if task.object.kind == "cart" else 0)


@pytest.mark.parametrize("name", ["single_object", "cart"])
def test_object_and_robot_do_not_touch_the_floor_and_the_target_is_visual(name: str) -> None:
    model = scene.build_model(Catalog().task(name))
    floor = model.geom("floor").id

    def collides(a: int, b: int) -> bool:
        ca, aa, cb, ab = (
            model.geom_contype[a],
            model.geom_conaffinity[a],
            model.geom_contype[b],
            model.geom_conaffinity[b],
        )
        return bool((ca & ab) or (cb & aa))

    for body in ("robot", "object"):
        bid = model.body(body).id
        for g in range(model.ngeom):
            if model.geom_bodyid[g] == bid:
                assert not collides(g, floor)
    marker = model.geom("target_marker").id
    assert model.geom_contype[marker] == model.geom_conaffinity[marker] == 0
    assert model.body("target").mocapid[0] >= 0
    assert np.allclose(model.mat_rgba[model.geom_matid[marker]][:3], [1.0, 0.85, 0.05])  # yellow


def with_ground_friction(task, model: str):
    return task.model_copy(update={"object": task.object.model_copy(update={"ground_friction": model})})


def sliding_resistance(model: mujoco.MjModel, headings: np.ndarray) -> np.ndarray:
    """The force (N) the box's friction rows put up against a slide at each heading (rad), read off the
    compiled model: each row (a slide joint, or a fixed tendon c_x x + c_y y) saturated at its frictionloss,
    pushing back along its own direction."""
    jx, jy = model.joint("object_x").id, model.joint("object_y").id
    rows = [(1.0, 0.0, model.dof_frictionloss[model.jnt_dofadr[jx]])]
    rows.append((0.0, 1.0, model.dof_frictionloss[model.jnt_dofadr[jy]]))
    for t in range(model.ntendon):
        adr, num = model.tendon_adr[t], model.tendon_num[t]
        coef = dict(zip(model.wrap_objid[adr : adr + num], model.wrap_prm[adr : adr + num], strict=True))
        assert set(coef) == {jx, jy}
        rows.append((coef[jx], coef[jy], model.tendon_frictionloss[t]))
    return sum(f * np.abs(cx * np.cos(headings) + cy * np.sin(headings)) for cx, cy, f in rows)


def test_robot_is_go2_sized_and_box_friction_is_coulomb() -> None:
    task = Catalog().task("single_object")
    model = scene.build_model(task)
    robot = model.geom("robot_box").id
    assert np.allclose(2 * model.geom_size[robot], planar.ROBOT.size)
    assert model.body("robot").subtreemass[0] == pytest.approx(15.0)
    obj = task.object
    f = obj.friction * obj.mass * scene.GRAVITY
    # isotropic: mu m g against a slide at any heading, within the 12-gon's 1 / cos(15 deg)
    resist = sliding_resistance(model, np.radians(np.arange(0.0, 180.0, 0.25))) / f
    assert resist.min() > 0.97 and resist.max() < 1.02 and resist.mean() == pytest.approx(1.0, abs=1e-3)
    assert model.ntendon == scene.FRICTION_DIRECTIONS - 2
    # axis-aligned: mu m g on x and y, a square whose diagonal offers sqrt(2) times that
    legacy = scene.build_model(with_ground_friction(task, "axis_aligned"))
    assert legacy.ntendon == 0
    assert sliding_resistance(legacy, np.radians([0.0, 90.0, 45.0])) / f == pytest.approx([1, 1, 2**0.5])
    # yaw, either model: a uniformly loaded square's friction torque arm is 0.383 of its side
    for m in (model, legacy):
        assert m.dof_frictionloss[5] / f == pytest.approx(0.3826 * obj.size[0], rel=0.01)


def test_go2_scene_box_friction_is_isotropic_too() -> None:
    # the Go2 world keeps its pyramidal cones and 200 Hz: the friction rows are the same
    task = Catalog().task("single_object").model_copy(update={"robot": "go2"})
    heads = np.radians([0.0, 15.0, 45.0])
    dist = {}
    for model_name in ("isotropic", "axis_aligned"):
        model = scene.build_model(with_ground_friction(task, model_name))
        qx = model.jnt_qposadr[model.joint("object_x").id]
        vx = model.jnt_dofadr[model.joint("object_x").id]
        out = []
        for h in heads:  # from (2, 0), away from the Go2 at the origin
            data = mujoco.MjData(model)
            data.qpos[qx : qx + 2] = [2.0, 0.0]
            data.qvel[vx : vx + 2] = [2.0 * np.cos(h), 2.0 * np.sin(h)]
            mujoco.mj_step(model, data, round(1.0 / model.opt.timestep))
            assert np.abs(data.qvel[vx : vx + 3]).max() < 1e-6
            out.append(np.hypot(data.qpos[qx] - 2.0, data.qpos[qx + 1]))
        dist[model_name] = np.array(out)
    iso, legacy = dist["isotropic"], dist["axis_aligned"]
    assert iso.max() / iso.min() < 1.04
    assert legacy[2] / legacy[0] == pytest.approx(0.70, abs=0.02)


def test_axis_aligned_ground_friction_is_hash_neutral() -> None:
    from caiman.spec import hashed_dump

    task = Catalog().task("single_object")
    legacy = with_ground_friction(task, "axis_aligned")
    before = legacy.model_dump(mode="json")
    del before["object"]["ground_friction"]  # a spec from before the field: it hashes as it did
    del before["arena"]  # (another field added later, also at its hash-neutral value)
    assert hashed_dump(legacy) == before
    assert hashed_dump(task)["object"]["ground_friction"] == "isotropic"  # the new default is hashed


def test_go2_is_built_here_and_other_robots_are_not() -> None:
    # the Go2 scene itself is tested in tests/test_sim_go2_env.py
    task = Catalog().task("single_object").model_copy(update={"robot": "go2"})
    assert scene.build_model(task).body("robot").subtreemass[0] == pytest.approx(15.2, abs=0.05)
    with pytest.raises(NotImplementedError):
        scene.build_mjcf(task.model_copy(update={"robot": "spot"}))


def test_cart_damper_limits_are_anisotropic() -> None:
    obj = Catalog().task("cart").object
    lim = scene.cart_damper_limits(obj, obj.mass, obj.friction)
    lateral, rolling = lim[0], lim[1]
    assert lateral / rolling == pytest.approx(obj.friction / obj.rolling_friction)
    model = mujoco.MjModel.from_xml_string(scene.build_mjcf(Catalog().task("cart")))
    ids = [model.actuator(a).id for a in scene.CART_DAMPERS]
    assert np.allclose(model.actuator_forcerange[ids, 1], lim)
