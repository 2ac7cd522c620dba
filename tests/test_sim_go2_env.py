"""PushEnv with robot go2: the Go2 scene of every task, the LL policy run under the HL (the same
observation and physics as the LL env), standing, falls, contact, checkpoints, and the policy lookup."""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.lowlevel.train import train_lowlevel
from caiman.lowlevel_catalog import load_lowlevel
from caiman.orchestrate.lowlevel_policy import POLICY_ENV, load_lowlevel_policy, lowlevel_policy_for
from caiman.sim import go2_velocity as llenv
from caiman.sim import go2_velocity_terms as llterms
from caiman.sim import scene
from caiman.sim.env import PushEnv
from caiman.sim.lowlevel.factory import make_lowlevel
from caiman.sim.lowlevel.go2 import Go2LowLevel
from caiman.sim.robots import go2
from caiman.spec import RandomizationSpec

from .tracking import use_store

TASKS = Catalog().names("tasks")
TINY = {"train.num_envs": 8, "train.iterations": 2, "train.eval_episodes": 0, "train.nthread": 1}
N = 4


def go2_task(name: str, **update):
    return Catalog().task(name).model_copy(update={"robot": "go2", **update})


class Zeros(torch.nn.Module):
    """A policy that always outputs the zero action: the PD targets stay at the nominal (holding) pose."""

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], 12)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory) -> Path:
    """A policy trained for 2 tiny PPO iterations and exported as `caiman lowlevel train` does
    (policy.pt and spec.json in its workdir)."""
    torch.set_num_threads(1)
    result = train_lowlevel(load_lowlevel("go2", "smoke", TINY), tmp_path_factory.mktemp("ll"), nthread=1)
    assert (result.policy.parent / "spec.json").is_file()
    return result.policy


@pytest.fixture(scope="module")
def zeros_policy(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("zeros") / "policy.pt"
    torch.jit.script(Zeros()).save(str(path))
    return path


@pytest.fixture
def policy(tiny_policy: Path, monkeypatch) -> Path:
    monkeypatch.setenv(POLICY_ENV, str(tiny_policy))
    return tiny_policy


# --------------------------------------------------------------------------- scene


@pytest.mark.parametrize("name", TASKS)
def test_go2_scene_of_every_task(name: str) -> None:
    planar_task = Catalog().task(name)
    task = go2_task(name)
    planar, model = scene.build_model(planar_task), scene.build_model(task)
    assert model.opt.timestep == go2.PHYSICS_DT == 0.005 != task.physics_dt  # the Go2's rate, not the task's
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    robot = model.body("robot").id
    assert model.body_subtreemass[robot] == pytest.approx(15.2, abs=0.05)  # published Go2 mass
    assert model.body_mass[robot] == pytest.approx(go2.BASE_MASS)
    root = model.joint("robot_root")
    assert root.type[0] == mujoco.mjtJoint.mjJNT_FREE and root.qposadr[0] == 0 and root.dofadr[0] == 0
    assert [model.joint(j).qposadr[0] for j in go2.JOINT_NAMES] == list(range(7, 19))
    assert (model.nq, model.nv) == (19 + 3, 18 + 3)  # the Go2, then the planar object
    ndamper = len(scene.CART_DAMPERS) if task.object.kind == "cart" else 0
    assert model.nu == 12 + ndamper
    assert [model.actuator(i).name for i in range(12)] == list(go2.ACTUATOR_NAMES)
    assert model.actuator_gainprm[:12, 0] == pytest.approx(np.full(12, go2.KP))
    # the same world as the planar scene: object, walls, target
    for g in range(planar.ngeom):
        name_g = planar.geom(g).name
        if name_g and not name_g.startswith("robot"):
            assert model.geom(name_g).size == pytest.approx(planar.geom(g).size), name_g
            assert model.geom(name_g).pos == pytest.approx(planar.geom(g).pos), name_g
    for j in scene.OBJECT_JOINTS:
        assert model.joint(j).qposadr[0] == planar.joint(j).qposadr[0] + 16
    # sensors: the planar scene's contacts, plus the Go2's own
    for s in (scene.SENSOR_ROBOT_OBJECT, scene.SENSOR_OBJECT_WALL, scene.SENSOR_ROBOT_OBJECT_FORCE):
        assert model.sensor(s).id >= 0
    for s in (*go2.FOOT_SENSORS, go2.TRUNK_SENSOR):
        assert model.sensor(s).id >= 0
    assert model.nsensordata == 1 + 1 + 3 + 5

    def collides(a: str, b: str) -> bool:
        ga, gb = model.geom(a), model.geom(b)
        return bool((ga.contype[0] & gb.conaffinity[0]) or (gb.contype[0] & ga.conaffinity[0]))

    assert collides("trunk", "floor") and collides("trunk", "object_box")
    for foot in go2.FOOT_GEOMS:
        assert collides(foot, "floor") and not collides(foot, "object_box")
    for g in range(model.ngeom):
        if model.geom(g).name.startswith("wall"):
            assert collides("trunk", model.geom(g).name) and not collides("FR_foot", model.geom(g).name)
    assert not collides("object_box", "floor")  # the object stays planar, as with the planar robot


# --------------------------------------------------------------------------- env


def test_steps_with_random_commands_as_planar(policy: Path) -> None:
    planar = PushEnv(Catalog().task("multi_wall"), N, seed=0, nthread=1)
    env = PushEnv(go2_task("multi_wall"), N, seed=0, nthread=1, lowlevel_policy=load_lowlevel_policy())
    assert isinstance(env.lowlevel, Go2LowLevel) and env.cfg["lowlevel"] == "go2"
    assert env.cfg["lowlevel_policy"] == str(policy)
    assert env.lowlevel.spec.profile == "smoke"  # read from the spec.json beside the policy
    dims = dict(planar.obs_dims, full=planar.obs_dims["full"] - 6 + 37)  # qpos 19 + qvel 18, not 3 + 3
    assert env.obs_dims == dims
    g = torch.Generator().manual_seed(0)
    p_obs, p_extras = planar.step(torch.zeros(N, 3))[0], planar.step(torch.zeros(N, 3))[3]
    for _ in range(4):
        t0 = env._time.copy()
        cmd = (torch.rand(N, 3, generator=g) * 2 - 1) * torch.tensor([1.0, 0.6, 1.2])
        obs, rew, dones, extras = env.step(cmd)
        assert np.allclose(env._time - t0, 0.2) or dones.any()
        for key, d in dims.items():
            assert (
                obs[key].shape == (N, d)
                and obs[key].dtype == torch.float32
                and torch.isfinite(obs[key]).all()
            )
            assert obs[key].shape[1] == p_obs[key].shape[1] or key == "full"
        assert set(extras) == set(p_extras)
        for key, value in extras.items():
            if key != "log":
                assert value.shape == p_extras[key].shape and value.dtype == p_extras[key].dtype, key
                assert torch.isfinite(value.float()).all(), key
        assert "env/falls" in extras["log"]
        assert env.last_samples.shape == (N, 10 * 4, env.model.nsensordata)  # every physics step
        assert np.allclose(obs["policy"][:, 14:17].numpy(), cmd.numpy(), atol=1e-6)  # the previous command
    s = obs["state"].numpy()
    assert np.allclose(obs["policy"][:, 6:12].numpy(), s[:, 0:6], atol=1e-6)
    assert np.allclose(extras["achieved_velocity"].numpy(), s[:, 6:9])
    f = obs["full"].numpy()
    assert np.allclose(f[:, 0:2], s[:, 0:2], atol=1e-6)  # base x, y lead the Go2's qpos
    yaw = env.lowlevel.pose()[:, 2]
    assert np.allclose(np.cos(yaw), np.cos(s[:, 2]), atol=1e-5)


def test_runs_the_ll_policy_exactly_as_the_ll_env(policy: Path) -> None:
    """Same start, command and policy: the HL scene's Go2 follows the LL env's trajectory (the
    observation is the LL env's, the physics the same; the object is out of the way)."""
    env = PushEnv(
        go2_task("single_object", randomization=RandomizationSpec()),
        N,
        seed=1,
        nthread=1,
        lowlevel_policy=load_lowlevel_policy(),
    )
    env.place(np.arange(N), obj=np.array([20.0, 20.0, 0.0]))
    yaw = env.lowlevel.pose()[:, 2].copy()
    ll = llenv.Go2VelocityEnv(
        env.lowlevel.spec, N, seed=0, nthread=1, randomize=False, pushes=False, noise=False
    )
    # the HL's reset pose is the LL env's (its keyframe's height and joint angles), at the HL's (x, y, yaw)
    assert np.array_equal(ll._qpos[:, 2], env._qpos[:, 2])
    assert np.array_equal(ll._qpos[:, 7:19], env._qpos[:, 7:19])
    assert np.allclose(env._qpos[:, 3:7], np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1))
    ll._qpos[:] = env._qpos[:, :19]
    cmd = np.array([[0.6, 0.0, 0.0], [0.0, 0.4, 0.0], [0.0, 0.0, 1.0], [0.4, -0.3, 0.5]])
    ll.command[:] = cmd
    ll.command_timer[:] = 10**6
    ll._obs = ll._observations()
    seen: list[torch.Tensor] = []
    inner = env.lowlevel.policy
    env.lowlevel.policy = lambda x: (seen.append(x.clone()), inner(x))[1]
    actor = torch.jit.load(str(policy))
    for _ in range(3):
        env.step(torch.from_numpy(cmd).float())
        for k in range(10):
            obs = ll.get_observations()["policy"]
            assert torch.allclose(obs, seen[-10 + k], atol=1e-5)
            with torch.inference_mode():
                ll.step(actor(obs))
        assert np.abs(ll._qpos - env._qpos[:, :19]).max() < 1e-9
        assert np.abs(ll._qvel - env._qvel[:, :18]).max() < 1e-7
        assert np.array_equal(ll.action, env.lowlevel.action)


def test_zero_actions_hold_the_standing_pose(zeros_policy: Path, monkeypatch) -> None:
    """The zero action is the holding pose (go2.holding_ctrl): under it the Go2 stands for 2 s. (The
    tiny policy is not trained to stand, so standing is shown with the LL's holding behaviour.)"""
    monkeypatch.setenv(POLICY_ENV, str(zeros_policy))
    env = PushEnv(go2_task("single_object"), N, seed=2, nthread=1, lowlevel_policy=load_lowlevel_policy())
    assert env.lowlevel.spec.profile == "default"  # no spec.json beside it: the built-in spec
    start = env.lowlevel.pose().copy()
    heights = []
    for _ in range(10):  # 2 s
        _, _, dones, extras = env.step(torch.zeros(N, 3))
        assert not dones.any() and not extras["unstable"].any()
        heights.append(env._qpos[:, 2].copy())
    heights = np.array(heights)
    assert np.abs(heights - go2.standing_height()).max() < 0.01
    assert np.abs(heights[3:] - heights[-1]).max() < 0.002
    assert np.abs(env.lowlevel.pose() - start).max() < 0.01  # it stays where it was put
    holding = go2.holding_ctrl(go2.go2_model())
    assert env.batch.bind("ctrl")[:, :12] == pytest.approx(np.tile(holding, (N, 1)))
    assert env._qpos[:, 7:19] == pytest.approx(np.tile(go2.standing_joints(), (N, 1)), abs=0.03)


def test_trunk_contact_with_the_box_is_seen(zeros_policy: Path, monkeypatch) -> None:
    monkeypatch.setenv(POLICY_ENV, str(zeros_policy))
    task = go2_task("single_object")
    env = PushEnv(task, 2, seed=3, nthread=1, lowlevel_policy=load_lowlevel_policy())
    gap = go2.TRUNK_HALF[0] + task.object.size[0] / 2
    env.place(
        [0, 1], robot=np.array([[1.5 - gap + 0.005, 0.0, 0.0], [0.0, 0.0, np.pi]]), obj=np.array([1.5, 0, 0])
    )
    _, _, dones, extras = env.step(torch.zeros(2, 3))
    assert extras["contact"].tolist() == [True, False] and not dones.any()
    force = env.last_samples[:, :, env.sensor_columns(scene.SENSOR_ROBOT_OBJECT_FORCE)]
    assert np.abs(force[0]).max() > 0 and np.abs(force[1]).max() == 0


def test_a_fallen_go2_is_reset(zeros_policy: Path, monkeypatch) -> None:
    monkeypatch.setenv(POLICY_ENV, str(zeros_policy))
    env = PushEnv(go2_task("single_object"), 3, seed=4, nthread=1, lowlevel_policy=load_lowlevel_policy())
    env._qpos[1, 3:7] = [0.0, 1.0, 0.0, 0.0]  # upside down
    env._qpos[1, 2] = 0.5
    _, _, dones, extras = env.step(torch.zeros(3, 3))
    assert dones.tolist() == [0, 1, 0] and extras["unstable"].tolist() == [False, True, False]
    assert extras["log"]["env/falls"] == 1.0 and env.unstable_resets == 1
    assert env.episode_length_buf.tolist() == [1, 0, 1]
    assert env._qpos[1, 2] == pytest.approx(go2.standing_height(), abs=1e-5)  # standing again
    assert np.abs(env.lowlevel.action).max() == 0


def test_state_dict_round_trip_is_exact(policy: Path) -> None:
    env = PushEnv(go2_task("single_wall"), N, seed=5, nthread=1, lowlevel_policy=load_lowlevel_policy())
    g = torch.Generator().manual_seed(1)
    cmds = [(torch.rand(N, 3, generator=g) * 2 - 1) for _ in range(6)]
    for c in cmds[:3]:
        env.step(c)
    state = copy.deepcopy(env.state_dict())
    assert state["lowlevel"]["action"].shape == (N, 12) and np.abs(state["lowlevel"]["action"]).max() > 0

    def run(e: PushEnv) -> list[np.ndarray]:
        out = []
        for c in cmds[3:]:
            obs, rew, dones, extras = e.step(c)
            out += [obs[k].numpy().copy() for k in sorted(e.obs_dims)]
            out += [rew.numpy().copy(), dones.numpy().copy(), extras["next_state"].numpy().copy()]
            out += [e._qpos.copy(), e._qvel.copy(), e.lowlevel.action.copy()]
        return out

    first = run(env)
    env.load_state_dict(copy.deepcopy(state))
    again = run(env)
    fresh = PushEnv(go2_task("single_wall"), N, seed=99, nthread=1, lowlevel_policy=load_lowlevel_policy())
    fresh.load_state_dict(copy.deepcopy(state))
    restored = run(fresh)
    for a, b, c in zip(first, again, restored, strict=True):
        assert np.array_equal(a, b) and np.array_equal(a, c)


# --------------------------------------------------------------------------- the policy lookup


def test_no_policy_is_one_spec_error_naming_the_training_command(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv(POLICY_ENV, raising=False)
    task = go2_task("single_object")
    model = scene.build_model(task)
    with pytest.raises(SpecError, match="caiman lowlevel train --robot go2") as err:
        make_lowlevel(task, model)  # the simulator never looks one up itself
    assert "\n" not in str(err.value) and POLICY_ENV in str(err.value)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'none' / 'mlflow.db'}")
    with pytest.raises(SpecError, match="caiman lowlevel train --robot go2") as err:
        make_lowlevel(task, model, lowlevel_policy_for(task))
    assert "\n" not in str(err.value) and POLICY_ENV in str(err.value)
    assert not (tmp_path / "none").exists()
    use_store(tmp_path, monkeypatch)  # an empty, migrated store
    with pytest.raises(SpecError, match="caiman lowlevel train --robot go2") as err:
        make_lowlevel(task, model, lowlevel_policy_for(task))
    assert "\n" not in str(err.value) and "lowlevel-go2@latest" in str(err.value)
    monkeypatch.setenv(POLICY_ENV, str(tmp_path / "missing.pt"))
    with pytest.raises(SpecError, match="no such file.*caiman lowlevel train --robot go2"):
        make_lowlevel(task, model, lowlevel_policy_for(task))
    (tmp_path / "junk.pt").write_text("not torchscript")
    monkeypatch.setenv(POLICY_ENV, str(tmp_path / "junk.pt"))
    with pytest.raises(SpecError, match="not a TorchScript low-level policy"):
        make_lowlevel(task, model, lowlevel_policy_for(task))


def test_registered_policy_and_its_spec_are_used(tmp_path: Path, monkeypatch) -> None:
    use_store(tmp_path, monkeypatch)
    monkeypatch.delenv(POLICY_ENV, raising=False)
    from caiman.lowlevel.train import MlflowLowLevelSink

    spec = load_lowlevel("go2", None, {**TINY, "train.iterations": 1})
    train_lowlevel(spec, tmp_path / "work", sink=MlflowLowLevelSink.open(spec), nthread=1)
    task = go2_task("single_object")
    ll = make_lowlevel(task, scene.build_model(task), lowlevel_policy_for(task))
    assert isinstance(ll, Go2LowLevel) and ll.source == "lowlevel-go2 version 1"
    assert ll.spec == spec  # the run's spec.json, not the built-in one
    x = torch.randn(3, llterms.POLICY_DIM)
    assert torch.equal(ll.policy(x), torch.jit.load(str(tmp_path / "work" / "policy.pt"))(x))


def test_a_task_or_scene_that_does_not_fit_the_policy_is_refused(
    zeros_policy: Path, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.setenv(POLICY_ENV, str(zeros_policy))
    task = go2_task("single_object", ll_dt=0.04, physics_dt=0.01)
    with pytest.raises(SpecError, match="ll_dt.*0.02"):
        make_lowlevel(task, scene.build_model(task), lowlevel_policy_for(task))
    policy = tmp_path / "policy.pt"
    shutil.copyfile(zeros_policy, policy)
    spec = json.loads(load_lowlevel("go2").model_dump_json())
    spec["control"]["kp"] = 30.0  # trained with other gains than the scene's servos
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    monkeypatch.setenv(POLICY_ENV, str(policy))
    task = go2_task("single_object")
    with pytest.raises(ValueError, match="servos"):
        make_lowlevel(task, scene.build_model(task), lowlevel_policy_for(task))


# --------------------------------------------------------------------------- HL training on the Go2

# Every task and every method once: six short HL trainings on the Go2 under the tiny LL policy.
PAIRS = [
    ("single_object", "heuristics"),
    ("single_wall", "cai_kinematic"),
    ("multi_wall", "cai_learned"),
    ("cart", "rnd_full"),
    ("single_wall_random_target", "rnd_object"),
    ("single_object", "caiman"),
]
GO2_RUN = {
    "task.robot": "go2",
    "train.num_envs": 4,
    "train.iterations": 2,
    "train.eval_interval": 2,
    "train.eval_episodes": 4,
    "train.eval_num_envs": 4,
    "train.checkpoint_interval": 1,
    "train.dynamics.batch_size": 16,
    "train.dynamics.warmup_transitions": 16,
}


def test_pairs_cover_every_task_and_method() -> None:
    assert {t for t, _ in PAIRS} == set(TASKS) and {m for _, m in PAIRS} == set(Catalog().names("methods"))


@pytest.mark.parametrize(("task", "method"), PAIRS)
def test_every_task_and_method_trains_on_the_go2(
    policy: Path, tmp_path: Path, task: str, method: str
) -> None:
    from caiman.learn.trainer import Trainer
    from caiman.orchestrate.expand import resolve_single

    from .test_trainer import ListSink

    spec = resolve_single(Catalog(), task, method, 0, "smoke", GO2_RUN)
    sink = ListSink()
    trainer = Trainer(spec, tmp_path / "run", sink=sink, nthread=1, lowlevel_policy=load_lowlevel_policy())
    assert isinstance(trainer.env.lowlevel, Go2LowLevel)
    result = trainer.train()
    assert result.iterations == 2 and sink.checkpoints == [1, 2]
    rows = dict(sink.rows)
    assert sorted(rows) == [0, 1, 2]  # an evaluation before training, then one row per iteration
    values = [v for m in rows.values() for v in m.values()]
    assert np.isfinite(values).all()
    assert 0.0 <= rows[2]["eval/success_rate"] <= 1.0 and rows[2]["env/unstable_resets"] == 0
    bonus = {"cai": "reward/cai", "rnd": "reward/rnd", "heuristic": "reward/heuristic"}.get(spec.method.bonus)
    if bonus:
        assert bonus in rows[2]


def test_a_resumed_run_keeps_the_lowlevel_policy_it_started_with(
    tiny_policy: Path, zeros_policy: Path, tmp_path: Path, monkeypatch
) -> None:
    """The HL run pins its LL policy (a copy in its workdir, logged to its MLflow run); a resume under
    another CAIMAN_LOWLEVEL_POLICY (or a newer registered version) still walks with the first one."""
    from caiman.learn.trainer import Trainer
    from caiman.orchestrate.artifacts import finish_run
    from caiman.orchestrate.expand import resolve_single
    from caiman.orchestrate.lowlevel_policy import run_lowlevel_policy
    from caiman.track.run import RunTracker

    from .test_trainer import Interrupt

    use_store(tmp_path, monkeypatch)
    monkeypatch.setenv(POLICY_ENV, str(tiny_policy))
    spec = resolve_single(Catalog(), "single_object", "heuristics", 0, "smoke", GO2_RUN)
    work = tmp_path / "run"

    def stop_after_one(it, metrics):
        if it == 1:
            raise Interrupt

    def start(tracker: RunTracker, **kw) -> Trainer:  # what caiman.orchestrate.execute does
        ll = run_lowlevel_policy(spec.task, work / "lowlevel")
        tracker.log_lowlevel(work / "lowlevel")
        return Trainer(spec, work, sink=tracker, nthread=1, lowlevel_policy=ll, **kw)

    with pytest.raises(Interrupt):
        start(RunTracker.open(spec), progress=stop_after_one).train()
    pinned = work / "lowlevel" / "policy.pt"
    assert pinned.is_file() and (work / "lowlevel" / "spec.json").is_file()

    monkeypatch.setenv(POLICY_ENV, str(zeros_policy))  # what a fresh run would now pick up
    tracker = RunTracker.open(spec)
    trainer = start(tracker)
    assert f"(pinned at {pinned})" in trainer.lowlevel_policy.source
    assert str(tiny_policy) in trainer.env.lowlevel.source
    assert trainer.env.lowlevel.policy is trainer.lowlevel_policy.module  # one loaded policy serves all
    x = torch.randn(5, llterms.POLICY_DIM)
    assert torch.equal(trainer.env.lowlevel.policy(x), torch.jit.load(str(tiny_policy))(x))
    assert not torch.equal(trainer.env.lowlevel.policy(x), torch.zeros(5, 12))
    trainer.train()
    finish_run(tracker, trainer)

    run = tracker.client.get_run(tracker.run_id)
    assert run.data.tags["caiman.lowlevel_policy"] == str(tiny_policy)
    logged = {a.path for a in tracker.client.list_artifacts(tracker.run_id, "lowlevel")}
    assert logged == {"lowlevel/policy.pt", "lowlevel/spec.json", "lowlevel/source.txt"}
