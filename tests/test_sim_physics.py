"""Planar physics: velocity tracking in the robot frame, pushing, walls, a flat box, the cart's asymmetry."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from caiman.catalog import Catalog
from caiman.sim import PushEnv
from caiman.spec import TaskSpec

FAR = np.array([-4.0, 4.0, 0.0])  # an object pose out of the robot's way


def nominal(name: str) -> TaskSpec:
    """A registry task without domain randomisation."""
    task = Catalog().task(name)
    return task.model_copy(
        update={
            "randomization": task.randomization.model_copy(
                update={"object_mass": None, "object_friction": None}
            )
        }
    )


def run(env: PushEnv, command, steps: int) -> list[dict]:
    """Step with a constant command; per step the extras (the env never times out here)."""
    a = torch.tensor(np.broadcast_to(command, (env.num_envs, 3)), dtype=torch.float32)
    out = []
    for _ in range(steps):
        env.episode_length_buf.zero_()
        _, _, _, extras = env.step(a)
        out.append(extras)
    return out


def test_robot_tracks_commands_in_its_own_frame() -> None:
    env = PushEnv(nominal("single_object"), 1, seed=0, nthread=1)
    env.place([0], robot=np.zeros(3), obj=FAR)
    ex = run(env, [0.5, 0.2, 0.0], 5)
    assert np.allclose(ex[-1]["achieved_velocity"][0].numpy(), [0.5, 0.2, 0.0], atol=1e-3)
    # facing world +y, the same command moves the robot along world +y and -x
    env.place([0], robot=np.array([0.0, 0.0, np.pi / 2]))
    ex = run(env, [0.5, 0.2, 0.0], 5)
    assert np.allclose(ex[-1]["achieved_velocity"][0].numpy(), [-0.2, 0.5, 0.0], atol=1e-3)
    obs = env.get_observations()["policy"][0].numpy()
    assert np.allclose(obs[0:6], [-0.2, 0.5, 0.0, 0.0, 0.0, 0.0], atol=1e-3)  # world-frame velocities
    assert obs[8] == pytest.approx(np.pi / 2, abs=1e-3)


def test_robot_turns_90_degrees_and_keeps_tracking_in_its_frame() -> None:
    env = PushEnv(nominal("single_object"), 1, seed=0, nthread=1)
    env.place([0], robot=np.zeros(3), obj=FAR)
    ex = run(env, [0.0, 0.0, 1.0], round((np.pi / 2) / 0.2))  # ~90 degrees at 1 rad/s
    assert ex[-1]["achieved_velocity"][0, 2].item() == pytest.approx(1.0, abs=1e-3)
    assert abs(env.lowlevel.pose()[0, 2] - np.pi / 2) < 0.15
    ex = run(env, [0.6, 0.0, 0.0], 4)
    yaw = env.lowlevel.pose()[0, 2]
    v = ex[-1]["achieved_velocity"][0].numpy()
    assert np.allclose(v, [0.6 * np.cos(yaw), 0.6 * np.sin(yaw), 0.0], atol=2e-3)


def test_pushed_box_moves_stays_flat_and_slows_the_robot() -> None:
    task = nominal("single_object")
    env = PushEnv(task, 1, seed=0, nthread=1)
    env.place([0], robot=np.array([0.6, 0.0, 0.0]), obj=np.array([1.5, 0.0, 0.0]))
    vz = []
    extras = []
    for _ in range(12):
        extras += run(env, [1.0, 0.0, 0.0], 1)
        model, data = env.batch.get_model(0), env.batch.get_data(0)
        mujoco.mj_forward(model, data)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, model.body("object").id, vel, 0)
        vz.append(vel[5])
        assert data.xmat[model.body("object").id][8] == pytest.approx(1.0)  # z axis stays vertical
    assert np.abs(vz).max() < 1e-9
    assert all(e["contact"][0] for e in extras[4:])
    obj_x = env.object_pose()[0, 0]
    assert obj_x > 2.5  # moved about a metre
    # Coulomb friction mu*m*g = 21.6 N against kv = 300: the robot runs about 7 % slow
    v = extras[-1]["achieved_velocity"][0, 0].item()
    assert 0.85 < v < 0.97
    assert extras[-1]["next_state"][0, 9].item() == pytest.approx(v, abs=1e-3)


def test_a_wall_stops_the_box() -> None:
    task = nominal("single_wall")
    env = PushEnv(task, 1, seed=0, nthread=1)
    env.place([0], robot=np.array([0.6, 0.0, 0.0]), obj=np.array([1.5, 0.0, 0.0]))
    run(env, [1.0, 0.0, 0.0], 25)
    wall = task.walls[0]
    face = wall.x - wall.thickness / 2 - task.object.size[0] / 2
    x = env.object_pose()[0, 0]
    assert face - 0.05 < x < face + 0.01
    assert abs(env.lowlevel.velocity()[0][0, 0]) < 0.02  # the robot is stopped too


def test_cart_moves_more_easily_along_its_wheels_than_sideways() -> None:
    env = PushEnv(nominal("cart"), 2, seed=0, nthread=1)
    # env 0 pushes the cart along its axis, env 1 against its flank
    env.place([0, 1], robot=np.array([0.6, 0.0, 0.0]), obj=np.array([[1.5, 0.0, 0.0], [1.5, 0.0, np.pi / 2]]))
    cols = env.sensor_columns("robot_force_x")
    forces = []
    for _ in range(12):
        run(env, [0.5, 0.0, 0.0], 1)
        forces.append(env.last_samples[:, :, cols].mean(axis=(1, 2)))
    along, sideways = np.mean(forces[-6:], axis=0)
    assert sideways > 8 * along
    # coasting: from 1 m/s the cart rolls about v^2 / (2 rho g) = 1.7 m along its axis, a few cm sideways
    env.place([0, 1], robot=FAR, obj=np.array([[1.5, 0.0, 0.0], [1.5, 0.0, 0.0]]))
    env._qvel[0, 3], env._qvel[1, 4] = 1.0, 1.0
    run(env, [0.0, 0.0, 0.0], 25)
    x, y = env.object_pose()[0, 0] - 1.5, env.object_pose()[1, 1]
    assert 1.4 < x < 2.0
    assert y < 0.5 * x


def test_domain_randomisation_sets_mass_and_friction_per_env() -> None:
    task = Catalog().task("single_object")
    env = PushEnv(task, 16, seed=3, nthread=1)
    body = env.model.body("object").id
    mass = env.batch.expand("body_mass")[:, body]
    lo, hi = task.randomization.object_mass
    assert np.all((mass >= lo) & (mass <= hi)) and mass.std() > 0.1
    assert np.allclose(mass, env.object_mass)
    fl = env.batch.expand("dof_frictionloss")[:, 3]
    assert np.allclose(fl, env.object_friction * env.object_mass * 9.81)
    cart = PushEnv(Catalog().task("cart"), 4, seed=3, nthread=1)
    rng = cart.batch.expand("actuator_forcerange")[:, 3, 1]
    assert np.allclose(rng, cart.object_friction * cart.object_mass * 9.81 / 2)
