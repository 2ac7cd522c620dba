"""PushEnv: the VecEnv contract, observation layout (Table I), determinism, partial resets, instability."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv

from caiman.catalog import Catalog
from caiman.sim.env import PushEnv
from caiman.sim.layout import POLICY, STATE

N = 8


def actions(seed: int, steps: int, n: int = N) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(steps, n, 3, generator=g) * 2 - 1) * torch.tensor([1.2, 0.8, 1.5])


@pytest.fixture(scope="module")
def task():
    return Catalog().task("single_object")


def test_vecenv_contract_and_observation_layout() -> None:
    task = Catalog().task("multi_wall")
    env = PushEnv(task, N, seed=0, nthread=1)
    assert isinstance(env, VecEnv)
    assert env.num_actions == 3 and env.max_episode_length == task.episode_steps == 100
    assert env.episode_length_buf.dtype == torch.long and env.episode_length_buf.shape == (N,)
    nw = len(task.walls)
    obs = env.get_observations()
    dims = {"policy": 17 + 3 * nw, "critic": 17 + 3 * nw, "state": 12, "object": 2, "full": 14 + 3 * nw}
    assert env.obs_dims == dims
    for key, d in dims.items():
        assert obs[key].shape == (N, d) and obs[key].dtype == torch.float32
    cmd = torch.tensor([[0.3, -0.2, 0.5]] * N)
    obs, rew, dones, extras = env.step(cmd)
    p, s = obs["policy"].numpy(), obs["state"].numpy()
    assert np.allclose(p[:, 6:9], s[:, 0:3]) and np.allclose(p[:, 9:12], s[:, 3:6])  # poses
    assert np.allclose(p[:, 12:14], task.target.xy)
    assert np.allclose(p[:, 14:17], cmd.numpy())  # previous action
    walls = np.array([[w.x, w.y, w.yaw] for w in task.walls]).reshape(-1)
    assert np.allclose(p[:, 17:], walls, atol=1e-6)
    assert np.allclose(p[:, 0:2], s[:, 6:8]) and np.allclose(p[:, 5], s[:, 8])  # world velocities
    assert np.allclose(obs["object"].numpy(), s[:, 3:5])
    f = obs["full"].numpy()  # robot qpos, qvel; object pose, velocity; target; walls
    assert (
        np.allclose(f[:, 0:3], s[:, 0:3])
        and np.allclose(f[:, 6:9], s[:, 3:6])
        and np.allclose(f[:, 9:12], s[:, 9:12])
    )
    assert np.allclose(f[:, 12:14], task.target.xy) and np.allclose(f[:, 14:], walls, atol=1e-6)
    assert rew.shape == dones.shape == (N,)
    for key, shape in {
        "time_outs": (N,),
        "success": (N,),
        "achieved_velocity": (N, 3),
        "next_state": (N, 12),
        "contact": (N,),
        "final_distance": (N,),
        "unstable": (N,),
    }.items():
        assert extras[key].shape == shape, key
    assert extras["success"].dtype == torch.bool and isinstance(extras["log"]["env/unstable_resets"], float)
    assert np.allclose(extras["next_state"].numpy(), s, atol=1e-6)  # no reset this step
    assert np.allclose(extras["achieved_velocity"].numpy(), s[:, 6:9], atol=1e-6)
    dist = np.linalg.norm(s[:, 3:5] - task.target.xy, axis=1)
    assert np.allclose(extras["final_distance"].numpy(), dist, atol=1e-5)


def test_named_layouts_read_the_fields_the_simulator_holds() -> None:
    """caiman.sim.layout's names, which the learners and controllers read, pick the simulator's own
    poses, velocities, target and previous command (the literal Table I positions are the test above)."""
    task = Catalog().task("single_wall")
    env = PushEnv(task, N, seed=3, nthread=1)
    for cmd in actions(3, 4):
        obs, _, _, extras = env.step(cmd)
    p, s = obs["policy"].numpy().astype(np.float64), obs["state"].numpy().astype(np.float64)
    obj, robot = env.object_pose(), env.lowlevel.pose()
    lin, ang = env.lowlevel.velocity()
    assert np.allclose(s[:, STATE.object_pose], obj, atol=1e-6) and np.allclose(
        s[:, STATE.object_xy], obj[:, :2], atol=1e-6
    )
    assert np.allclose(s[:, STATE.object_yaw], obj[:, 2], atol=1e-6) and np.allclose(
        s[:, STATE.robot_yaw], robot[:, 2], atol=1e-6
    )
    assert np.allclose(s[:, STATE.robot_xy], robot[:, :2], atol=1e-6)
    assert np.allclose(s[:, STATE.robot_velocity], np.c_[lin[:, :2], ang[:, 2]], atol=1e-5)
    assert np.allclose(s[:, STATE.velocities], np.c_[s[:, STATE.robot_velocity], s[:, STATE.object_velocity]])
    assert np.allclose(p[:, POLICY.robot_pose], s[:, STATE.robot_pose]) and np.allclose(
        p[:, POLICY.robot_xy], robot[:, :2], atol=1e-6
    )
    assert np.allclose(p[:, POLICY.robot_yaw], robot[:, 2], atol=1e-6)
    assert np.allclose(p[:, POLICY.object_pose], obj, atol=1e-6) and np.allclose(
        p[:, POLICY.object_xy], obj[:, :2], atol=1e-6
    )
    assert np.allclose(p[:, POLICY.robot_lin_vel], lin, atol=1e-5) and np.allclose(
        p[:, POLICY.robot_ang_vel], ang, atol=1e-5
    )
    assert np.allclose(p[:, POLICY.target], env.target) and np.allclose(
        p[:, POLICY.prev_command], env.prev_action
    )
    walls = p[:, POLICY.walls_start :].reshape(N, len(task.walls), POLICY.wall_width)
    assert np.allclose(walls[0], [[w.x, w.y, w.yaw] for w in task.walls], atol=1e-6)
    assert env.obs_dims["policy"] == POLICY.width(len(task.walls)) and env.obs_dims["state"] == STATE.width
    assert np.allclose(extras["achieved_velocity"].numpy(), s[:, STATE.robot_velocity], atol=1e-6)


def test_commands_are_clipped_and_nonfinite_ones_stop_the_robot(task) -> None:
    env = PushEnv(task, 2, seed=0, nthread=1)
    obs, _, _, extras = env.step(torch.tensor([[10.0, -10.0, 10.0], [float("nan"), 0.1, 0.0]]))
    lim = task.command_limits
    assert np.allclose(obs["policy"][0, 14:17].numpy(), [lim.vx, -lim.vy, lim.wz])
    assert np.allclose(obs["policy"][1, 14:17].numpy(), [0.0, 0.0, 0.0])  # a NaN command stops the robot
    assert extras["log"]["env/nonfinite_actions"] == 1.0


def test_initial_states_follow_the_task_ranges(task) -> None:
    env = PushEnv(task, 256, seed=1, nthread=1)
    s = env.get_observations()["state"].numpy()
    r, o = task.robot_init, task.object_init
    assert (s[:, 0] >= r.x[0]).all() and (s[:, 0] <= r.x[1]).all()
    assert (s[:, 4] >= o.y[0]).all() and (s[:, 4] <= o.y[1]).all()
    assert (np.abs(s[:, 5]) <= o.yaw[1] + 1e-6).all()
    assert s[:, 2].std() > 1.0  # robot yaw over the whole circle
    assert np.allclose(s[:, 6:], 0.0)
    assert (np.linalg.norm(s[:, 0:2] - s[:, 3:5], axis=1) > 0.77).all()
    area = Catalog().task("single_wall_random_target")
    env = PushEnv(area, 64, seed=1, nthread=1)
    t = env.get_observations()["policy"][:, 12:14].numpy()
    assert (t[:, 0] >= area.target.x[0]).all() and (t[:, 0] <= area.target.x[1]).all() and t[:, 1].std() > 0.3
    assert np.allclose(t, env.target) and np.allclose(env._mocap[:, 0, :2], env.target)


def test_same_seed_same_trajectory_across_resets_and_thread_counts(task) -> None:
    acts = actions(0, 105)

    def rollout(seed: int, nthread: int) -> np.ndarray:
        env = PushEnv(task, N, seed=seed, nthread=nthread)
        out = [env.get_observations()["full"].numpy()]
        for a in acts:
            out.append(env.step(a)[0]["full"].numpy())
        return np.stack(out)

    a, b = rollout(7, 1), rollout(7, 2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, rollout(8, 1))


def test_timeouts_reset_all_envs_at_the_episode_length(task) -> None:
    env = PushEnv(task, N, seed=0, nthread=1)
    a = torch.zeros(N, 3)
    for _ in range(99):
        _, _, dones, extras = env.step(a)
        assert not dones.any()
    before = env.get_observations()["state"].clone()
    obs, _, dones, extras = env.step(a)
    assert dones.all() and extras["time_outs"].all() and not extras["unstable"].any()
    assert (env.episode_length_buf == 0).all()
    assert np.allclose(extras["next_state"].numpy(), before.numpy(), atol=1e-5)  # nothing moved
    assert not np.allclose(obs["state"][:, :6].numpy(), before[:, :6].numpy())  # new initial poses
    assert "env/episode_success" in extras["log"]


def test_reset_touches_only_finished_envs(task) -> None:
    acts = actions(1, 6)
    ref, env = PushEnv(task, N, seed=0, nthread=1), PushEnv(task, N, seed=0, nthread=1)
    for i, a in enumerate(acts):
        if i == 3:
            env.episode_length_buf[2] = env.max_episode_length - 1  # env 2 ends at this step
        ro, _, _, _ = ref.step(a)
        eo, _, dones, extras = env.step(a)
        if i == 3:
            assert dones.tolist() == [i == 2 for i in range(N)]
            assert extras["time_outs"][2] and env.episode_length_buf[2] == 0
        keep = np.arange(N) != 2
        assert np.array_equal(ro["full"].numpy()[keep], eo["full"].numpy()[keep])
        if i >= 3:
            assert not np.array_equal(ro["full"].numpy()[2], eo["full"].numpy()[2])
    # the runner may randomise episode lengths: the env follows its buffer
    env.episode_length_buf = torch.full((N,), 99, dtype=torch.long)
    assert env.step(acts[0])[2].all()


@pytest.mark.parametrize("field", ["qvel", "qpos"])
def test_instability_in_one_sim_resets_only_that_env(task, field: str, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    acts = actions(2, 4)
    ref, env = PushEnv(task, N, seed=0, nthread=2), PushEnv(task, N, seed=0, nthread=2)
    for i, a in enumerate(acts):
        if i == 1:
            getattr(env, f"_{field}")[5, 3] = np.nan if field == "qvel" else 1e12
        ro, rr, _, _ = ref.step(a)
        eo, er, dones, extras = env.step(a)
        keep = np.arange(N) != 5
        assert np.array_equal(ro["full"].numpy()[keep], eo["full"].numpy()[keep])
        if i == 1:
            assert dones.tolist() == [j == 5 for j in range(N)]
            assert extras["unstable"][5] and not extras["time_outs"][5] and not extras["success"][5]
            assert extras["log"]["env/unstable_resets"] == 1.0
            assert env.episode_length_buf[5] == 0 and env.unstable_resets == 1
            assert (
                torch.isfinite(extras["next_state"]).all() and torch.isfinite(extras["final_distance"]).all()
            )
        assert all(torch.isfinite(v).all() for v in eo.values())
    assert not extras["unstable"].any()


def test_contact_flag_sees_robot_object_contact(task) -> None:
    env = PushEnv(task, 2, seed=0, nthread=1)
    env.place([0, 1], robot=np.array([[0.6, 0.0, 0.0], [-0.5, 0.0, np.pi]]), obj=np.array([1.5, 0.0, 0.0]))
    contact = []
    for _ in range(5):
        contact.append(env.step(torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))[3]["contact"].tolist())
    assert contact[0] == [False, False]
    assert [c[0] for c in contact[1:]] == [True] * 4  # robot 0 reaches the box within 0.2 s
    assert not any(c[1] for c in contact)  # robot 1 drives away


def test_works_with_rsl_rl_ppo_runner(task) -> None:
    from rsl_rl.runners import OnPolicyRunner

    env = PushEnv(task, 16, seed=0, nthread=1)
    mlp = {"class_name": "MLPModel", "hidden_dims": [32, 32], "activation": "elu", "obs_normalization": True}
    cfg = {
        "num_steps_per_env": 4,
        "save_interval": 1000,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "actor": {
            **mlp,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0, "std_type": "scalar"},
        },
        "critic": mlp,
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 1, "num_mini_batches": 2},
    }
    runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    runner.learn(num_learning_iterations=2)
    assert int(env.episode_length_buf.max()) == 8


def test_state_dict_resumes_exactly_with_randomised_mass_and_friction(task) -> None:
    acts = actions(3, 12)
    a = PushEnv(task, N, seed=5, nthread=1)
    for x in acts[:6]:
        a.step(x)
    a.episode_length_buf[: N // 2] = (
        a.max_episode_length - 3
    )  # half the envs reset (and redraw) after resuming
    state = a.state_dict()
    b = PushEnv(task, N, seed=99, nthread=1)  # other masses and frictions until it loads the checkpoint
    b.load_state_dict(state)
    for field in ("body_mass", "dof_frictionloss", "tendon_frictionloss"):  # the isotropic box's rows
        assert np.array_equal(a.batch.expand(field), b.batch.expand(field)), field
    for x in acts[6:]:
        ra, rb = a.step(x), b.step(x)
        assert np.array_equal(ra[0]["full"].numpy(), rb[0]["full"].numpy())
        assert np.array_equal(ra[2].numpy(), rb[2].numpy())
    assert np.array_equal(a.object_friction, b.object_friction) and (a.episode_length_buf < 6).sum() == N // 2


def test_an_object_leaving_the_arena_ends_its_episode_as_a_terminal_failure() -> None:
    """task.arena: the episode of an env whose object is outside ends at once, not as a timeout
    (so PPO does not bootstrap it), unsuccessful; envs inside run on, and no arena changes nothing."""
    from caiman.spec import ArenaSpec

    task = Catalog().task("single_object")
    inside = task.model_copy(update={"arena": ArenaSpec(x=(0.0, 6.0), y=(-3.0, 3.0))})
    env = PushEnv(inside, 4, seed=0, nthread=1)
    for _ in range(5):
        _, _, dones, extras = env.step(torch.zeros(4, 3))
        assert not dones.any() and not extras["out_of_bounds"].any()
    env.place([2], obj=np.array([6.5, 0.0, 0.0]))  # outside the arena's x range
    _, rewards, dones, extras = env.step(torch.zeros(4, 3))
    assert dones.tolist() == [0, 0, 1, 0] and extras["out_of_bounds"].tolist() == [False, False, True, False]
    assert not extras["time_outs"].any() and not extras["success"][2] and rewards[2] == 0
    assert extras["log"]["env/out_of_bounds"] == 1.0
    plain = PushEnv(task, 4, seed=0, nthread=1)
    plain.place([2], obj=np.array([6.5, 0.0, 0.0]))
    assert not plain.step(torch.zeros(4, 3))[2].any()
