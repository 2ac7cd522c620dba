"""Planar physics: velocity tracking in the robot frame, pushing, walls, a flat box, the cart's asymmetry,
the box's ground friction (isotropic, Coulomb, per-env randomisation, the legacy axis-aligned model)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from caiman.catalog import Catalog
from caiman.sim import scene
from caiman.sim.env import PushEnv
from caiman.spec import TaskSpec

FAR = np.array([-4.0, 4.0, 0.0])  # an object pose out of the robot's way


def nominal(name: str, **obj) -> TaskSpec:
    """A registry task without domain randomisation, with these ObjectSpec fields changed."""
    task = Catalog().task(name)
    return task.model_copy(
        update={
            "randomization": task.randomization.model_copy(
                update={"object_mass": None, "object_friction": None}
            ),
            "object": task.object.model_copy(update=obj),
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


@pytest.mark.parametrize("rolling, factor", [(None, 2.5), (0.03, 8.0)], ids=["as-committed", "rolling-0.03"])
def test_cart_moves_more_easily_along_its_wheels_than_sideways(rolling, factor) -> None:
    # the push force along the wheels is rolling resistance, across them Coulomb friction (mu 0.8):
    # measured 2.85x at the task's rolling friction 0.17, 8x and more at 0.03
    obj = {} if rolling is None else {"rolling_friction": rolling}
    env = PushEnv(nominal("cart", **obj), 2, seed=0, nthread=1)
    # env 0 pushes the cart along its axis, env 1 against its flank
    env.place([0, 1], robot=np.array([0.6, 0.0, 0.0]), obj=np.array([[1.5, 0.0, 0.0], [1.5, 0.0, np.pi / 2]]))
    cols = env.sensor_columns("robot_force_x")
    forces = []
    for _ in range(12):
        run(env, [0.5, 0.0, 0.0], 1)
        forces.append(env.last_samples[:, :, cols].mean(axis=(1, 2)))
    along, sideways = np.mean(forces[-6:], axis=0)
    assert sideways > factor * along
    # coasting: from 1 m/s the cart rolls about v^2 / (2 rho g) along its axis (0.30 m at the task's
    # rho 0.17, 1.7 m at 0.03), less sideways
    env.place([0, 1], robot=FAR, obj=np.array([[1.5, 0.0, 0.0], [1.5, 0.0, 0.0]]))
    env._qvel[0, 3], env._qvel[1, 4] = 1.0, 1.0
    run(env, [0.0, 0.0, 0.0], 25)
    x, y = env.object_pose()[0, 0] - 1.5, env.object_pose()[1, 1]
    rho = env.task.object.rolling_friction
    assert x == pytest.approx(1.0 / (2 * rho * scene.GRAVITY), rel=0.15)
    assert y < 0.5 * x


def slide(env: PushEnv, headings_deg, v0: float, seconds: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Launch env i's box from the origin at v0 along headings_deg[i], robots out of the way; coast until
    `seconds`. Returns the distance travelled and its direction minus the heading (deg), per env."""
    h = np.radians(headings_deg)
    env.place(np.arange(env.num_envs), robot=FAR, obj=np.zeros(3))
    env._qvel[:, env._ov] = np.stack([v0 * np.cos(h), v0 * np.sin(h), np.zeros_like(h)], axis=1)
    run(env, [0.0, 0.0, 0.0], round(seconds / env.task.hl_dt))
    assert np.abs(env._qvel[:, env._ov]).max() < 1e-6  # stopped
    p = env.object_pose()
    return np.hypot(p[:, 0], p[:, 1]), np.degrees(np.arctan2(p[:, 1], p[:, 0])) - headings_deg


# the brief's headings and some between the isotropic model's friction directions (every 30 deg)
HEADINGS = np.array([0, 15, 30, 45, 60, 90, -15, -30, -45, -60, 7.5, 22.5, 37.5, 52.5, 75, -82.5])


def test_box_slides_equally_far_at_every_heading() -> None:
    # isotropic: the friction polygon (a regular 12-gon) bounds the spread by 1 / cos(15 deg) = 1.035
    env = PushEnv(nominal("single_object"), len(HEADINGS), seed=0, nthread=1)
    dist, turn = slide(env, HEADINGS, v0=2.0)
    assert dist.max() / dist.min() < 1.04
    assert np.abs(turn).max() < 4.5  # and it keeps (almost) its heading
    # the legacy model is a square: at 45 deg the box meets sqrt(2) times the force and stops at 0.70x
    env = PushEnv(nominal("single_object", ground_friction="axis_aligned"), len(HEADINGS), seed=0, nthread=1)
    dist, turn = slide(env, HEADINGS, v0=2.0)
    at = dict(zip(HEADINGS.tolist(), dist, strict=True))
    assert at[45.0] / at[0.0] == pytest.approx(0.70, abs=0.02)
    assert at[-45.0] / at[90.0] == pytest.approx(0.70, abs=0.02)
    assert dist.max() / dist.min() > 1.4 and np.abs(turn).max() > 10


@pytest.mark.parametrize("mu, mass", [(0.4, 5.5), (0.3, 4.5), (0.3, 6.5), (0.5, 5.0)])
def test_stopping_distance_is_coulombs(mu: float, mass: float) -> None:
    # a box launched at v0 decelerates at mu g whatever its mass and stops after v0^2 / (2 mu g); within
    # 3.5 %: the 12-gon's +-1.8 % and the timestep's (0.01 s) -mu g dt / v0 ~ -1.3 %
    heads = np.array([0.0, 15.0, 45.0, -75.0])
    v0 = 3.0
    env = PushEnv(nominal("single_object", friction=mu, mass=mass), len(heads), seed=0, nthread=1)
    dist, _ = slide(env, heads, v0=v0)
    assert dist / (v0**2 / (2 * mu * scene.GRAVITY)) == pytest.approx(1.0, abs=0.035)


def test_box_goes_where_it_is_pushed_and_stays_flat() -> None:
    # the robot drives straight into the box's rear face at 0.5 m/s, both turned by the same heading
    heads = np.arange(0.0, 90.1, 7.5)
    th = np.radians(heads)
    u = np.stack([np.cos(th), np.sin(th)], axis=1)
    turn = {}
    for model in ("isotropic", "axis_aligned"):
        env = PushEnv(nominal("single_object", ground_friction=model), len(heads), seed=0, nthread=1)
        env.place(np.arange(len(heads)), robot=np.c_[-0.65 * u, th], obj=np.c_[0 * u, th])
        body, z = env.model.body("object").id, env.task.object.size[2] / 2
        for _ in range(15):
            run(env, [0.5, 0.0, 0.0], 1)
            for i in range(len(heads)):  # no rocking, hopping or sinking: height and tilt stay put
                model_i, data = env.batch.get_model(i), env.batch.get_data(i)
                mujoco.mj_kinematics(model_i, data)
                assert data.xpos[body][2] == pytest.approx(z, abs=1e-12)
                assert data.xmat[body][8] == pytest.approx(1.0, abs=1e-12)
        p = env.object_pose()
        assert (np.hypot(p[:, 0], p[:, 1]) > 1.1).all()  # moved about 1.2 m
        turn[model] = np.degrees(np.arctan2(p[:, 1], p[:, 0])) - heads
    assert np.abs(turn["isotropic"]).max() < 4.0
    assert np.abs(turn["axis_aligned"]).max() > 15.0  # the square friction steers it to the nearest axis
    # the box has the planar dofs only: none to rock, hop or sink with
    m = PushEnv(nominal("single_object"), 1, seed=0, nthread=1).model
    assert m.body_dofnum[m.body("object").id] == 3


def test_friction_randomisation_acts_per_env() -> None:
    task = Catalog().task("single_object")  # mass and friction drawn per env at every reset
    n = 4
    env = PushEnv(task, n, seed=3, nthread=1)
    lo, hi = task.randomization.object_friction
    assert (
        np.all((env.object_friction >= lo) & (env.object_friction <= hi)) and env.object_friction.std() > 0.02
    )
    mass = env.batch.expand("body_mass")[:, env.model.body("object").id]
    assert np.allclose(mass, env.object_mass) and mass.std() > 0.1
    heads = np.array([0.0, 20.0, 45.0, 70.0])  # off the axes, so the tendons' friction matters too
    v0 = 3.0
    coulomb = v0**2 / (2 * env.object_friction * scene.GRAVITY)
    dist, _ = slide(env, heads, v0=v0)
    assert dist / coulomb == pytest.approx(np.ones(n), abs=0.035)  # each env stops at its own distance
    # change env 2's friction only, through a checkpoint: env 2 slides 1.5x less far, the others as before
    state = env.state_dict()
    state["object_friction"][2] *= 1.5
    env.load_state_dict(state)
    again, _ = slide(env, heads, v0=v0)
    keep = np.arange(n) != 2
    assert np.array_equal(again[keep], dist[keep])
    assert again[2] / dist[2] == pytest.approx(1 / 1.5, rel=0.02)
    cart = PushEnv(Catalog().task("cart"), 4, seed=3, nthread=1)
    rng = cart.batch.expand("actuator_forcerange")[:, 3, 1]
    assert np.allclose(rng, cart.object_friction * cart.object_mass * 9.81 / 2)


# qpos and qvel (robot x, y, yaw, object x, y, yaw per env) after legacy_trajectory, recorded with the
# code before ObjectSpec.ground_friction existed (axis-aligned frictionloss, git 2f855c9 of the scene)
LEGACY_QPOS = [
    2.0597925570757956, 0.039862433688355035, 0.034057635331368595, 2.6865196089876626,
    -0.0003766161653573707, 0.03405669098568406, 0.5276358154388239, 0.9641524018952402,
    1.064569437553163, 1.0481288174816206, 1.5020102522655725, -0.009701511749279223,
    -4.0, 4.0, 0.0, 1.2277018593364761, 1.2277018593364761, 0.14571929218491725,
    -4.0, -4.0, 0.0, 2.0, -2.0, 0.5,
]  # fmt: skip
LEGACY_QVEL = [
    0.9480870418245608, 0.01535412555278496, -0.022026828844373018, 0.9473653968041635,
    0.001308061235854977, -0.021272240728181933, 0.22524390014941717, 0.6559056150938221,
    0.20375542272013586, 0.17043600377829257, 0.7056351186937474, -0.001902551258882816,
    0.0, 0.0, 0.0, 1.2803091304052708e-12, 1.2803091304052708e-12, 5.073444398506824e-20,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
]  # fmt: skip


def legacy_trajectory(task: TaskSpec) -> tuple[np.ndarray, np.ndarray]:
    """4 envs with domain randomisation: a push along x, a diagonal push, a free slide at 45 deg with spin,
    a box at rest; 8 HL steps."""
    env = PushEnv(task, 4, seed=11, nthread=1)
    env.place(
        [0, 1, 2, 3],
        robot=np.array([[0.6, 0.0, 0.0], [0.0, 0.0, np.pi / 4], [-4.0, 4.0, 0.0], [-4.0, -4.0, 0.0]]),
        obj=np.array([[1.5, 0.0, 0.3], [0.75, 0.75, 0.0], [1.0, 1.0, 0.0], [2.0, -2.0, 0.5]]),
    )
    env._qvel[2, env._ov] = [1.2, 1.2, 2.0]
    a = torch.tensor([[1.0, 0.0, 0.0], [0.8, 0.1, 0.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    for _ in range(8):
        env.episode_length_buf.zero_()
        env.step(a)
    return env._qpos.copy(), env._qvel.copy()


def test_axis_aligned_reproduces_the_legacy_model_bit_for_bit() -> None:
    task = Catalog().task("single_object")
    legacy = task.model_copy(
        update={"object": task.object.model_copy(update={"ground_friction": "axis_aligned"})}
    )
    model = scene.build_model(legacy)
    assert model.ntendon == 0 and not model.opt.disableflags  # the old scene: frictionloss on x, y, yaw only
    qpos, qvel = legacy_trajectory(legacy)
    assert np.array_equal(qpos.ravel(), LEGACY_QPOS) and np.array_equal(qvel.ravel(), LEGACY_QVEL)
    qpos, _ = legacy_trajectory(task)  # the isotropic default is another model
    assert not np.allclose(qpos.ravel(), LEGACY_QPOS, atol=1e-3)
