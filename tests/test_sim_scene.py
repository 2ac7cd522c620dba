"""Scene builder: every task compiles, the object stays planar and off the floor, markers are visual only."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from caiman.catalog import Catalog
from caiman.sim import scene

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
    for j in (*scene.ROBOT_JOINTS, *scene.OBJECT_JOINTS):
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


def test_robot_is_go2_sized_and_box_friction_is_coulomb() -> None:
    task = Catalog().task("single_object")
    model = scene.build_model(task)
    robot = model.geom("robot_box").id
    assert np.allclose(2 * model.geom_size[robot], scene.ROBOT.size)
    assert model.body("robot").subtreemass[0] == pytest.approx(15.0)
    obj = task.object
    fl = model.dof_frictionloss[3:6]
    assert fl[0] == fl[1] == pytest.approx(obj.friction * obj.mass * scene.GRAVITY)
    # a uniformly loaded square's friction torque arm is 0.383 of its side
    assert fl[2] / fl[0] == pytest.approx(0.3826 * obj.size[0], rel=0.01)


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
