"""Go2 low level: spec validation, the batched env (shapes, standing, rewards, resets), a short PPO run
that measurably improves tracking, checkpoint resume, TorchScript export, evaluation, MLflow registry."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from caiman.errors import SpecError
from caiman.lowlevel.evaluate import evaluate_lowlevel
from caiman.lowlevel.train import LowLevelTrainer, default_workdir, train_lowlevel
from caiman.lowlevel_catalog import load_lowlevel, load_lowlevel_spec, lowlevel_path
from caiman.sim import go2_velocity_terms as llterms
from caiman.sim.go2_velocity import Go2VelocityEnv
from caiman.sim.go2_velocity_terms import CRITIC_DIM, OBS_LAYOUT, POLICY_DIM
from caiman.sim.robots import go2
from caiman.spec.lowlevel import REWARD_TERMS, LowLevelSpec

from .tracking import use_store

# A tiny budget that every test shares (no final evaluation: tests call evaluate_lowlevel themselves).
TINY = {"train.num_envs": 8, "train.iterations": 2, "train.eval_episodes": 0, "train.nthread": 1}
# The learning probe: forward commands only on nominal physics, so that 40 tiny iterations show a
# clear trend. Measured (seeds 0, 1, 2; 32 envs x 24 steps x 40 iterations, ~6 s each): mean
# tracking RMS of vx over the first / last 5 iterations 0.956 / 0.603, 0.973 / 0.777, 0.937 / 0.606
# m/s; track_lin_vel_xy_exp per step 0.0022 / 0.0102, 0.0018 / 0.0057, 0.0022 / 0.0097.
PROBE = {
    "train.iterations": 40,
    "train.eval_episodes": 0,
    "train.nthread": 1,
    "commands.vx": [0.5, 1.0],
    "commands.vy": [0.0, 0.0],
    "commands.wz": [0.0, 0.0],
    "commands.standing_fraction": 0.0,
    "randomization.friction": None,
    "randomization.added_mass": None,
    "randomization.pd_scale": None,
    "randomization.push_interval_s": None,
}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def spec() -> LowLevelSpec:
    return load_lowlevel("go2", "smoke", TINY)


def tilt(qpos: np.ndarray) -> np.ndarray:
    """Angle between the base's z axis and vertical (rad), (N,)."""
    return np.arccos(np.clip(llterms.quat_to_matrix(qpos[:, 3:7])[:, 2, 2], -1, 1))


# --------------------------------------------------------------------------- spec


def test_shipped_spec_and_profile() -> None:
    s = load_lowlevel("go2")
    assert (s.robot, s.profile, s.model_name) == ("go2", "default", "lowlevel-go2")
    assert (s.timing.control_dt, s.timing.physics_dt, s.timing.substeps, s.timing.episode_steps) == (
        0.02,
        0.005,
        4,
        1000,
    )
    assert (s.control.kp, s.control.kd, s.control.action_scale) == (go2.KP, go2.KD, 0.25)
    assert s.train.steps_per_iteration == 24 and s.train.policy.actor_hidden_dims == [128, 64, 32]
    assert set(s.rewards.weights) <= set(REWARD_TERMS) and s.rewards.weights["track_lin_vel_xy_exp"] > 0
    smoke = load_lowlevel("go2", "smoke")
    assert smoke.profile == "smoke" and smoke.train.num_envs == 32 and smoke.train.iterations == 30
    assert smoke.model_name == "lowlevel-go2-smoke"  # never lowlevel-go2, the model a Go2 run loads
    # the identity leaves out iterations (a run can be extended) but not what changes the result
    assert load_lowlevel("go2", None, {"train.iterations": 7}).hash == s.hash
    assert load_lowlevel("go2", None, {"seed": 1}).hash != s.hash
    assert tuple(llterms.REWARDS) == REWARD_TERMS
    assert default_workdir(s).name == f"lowlevel-go2-{s.hash}"


@pytest.mark.parametrize(
    ("path", "value", "field", "words"),
    [
        ("timing.control_dt", -0.02, "timing.control_dt", "greater than 0"),
        ("timing.physics_dt", 0.003, "timing", "must divide"),
        ("control.kpp", 3, "control.kpp", "unknown field; allowed: action_clip"),
        ("commands.vx", [1.0, -1.0], "commands.vx", "exceeds upper bound"),
        ("rewards.weights.track_feet", 1.0, "rewards.weights", "unknown reward term 'track_feet'"),
        ("randomization.friction", [0.0, 1.0], "randomization.friction", "> 0"),
        ("train.num_envs", "lots", "train.num_envs", "valid integer"),
    ],
)
def test_a_bad_field_is_one_line_spec_error(tmp_path: Path, path: str, value, field: str, words: str) -> None:
    data = yaml.safe_load(lowlevel_path("go2").read_text())
    node = data
    *parents, leaf = path.split(".")
    for part in parents:
        node = node[part]
    node[leaf] = value
    file = tmp_path / "go2.yaml"
    file.write_text(yaml.safe_dump(data))
    with pytest.raises(SpecError) as exc:
        load_lowlevel_spec(file)
    text = str(exc.value)
    assert "\n" not in text and text.startswith(f"{file}: {field}: "), text
    assert words in text, text


def test_profile_and_override_errors(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match=r"profile 'fast'.*known: default, smoke"):
        load_lowlevel("go2", "fast")
    with pytest.raises(SpecError, match=r"robot 'spot'.*known: go2"):
        load_lowlevel("spot")
    with pytest.raises(SpecError, match=r"train.num_envs: Input should be greater than 0"):
        load_lowlevel("go2", "smoke", {"train.num_envs": 0})
    with pytest.raises(SpecError, match=r"train.numenvs: unknown field"):
        load_lowlevel("go2", None, {"train.numenvs": 4})
    bad = tmp_path / "p.yaml"
    bad.write_text(lowlevel_path("go2").read_text().replace("train.num_envs: 32", "train.num_envs: -1"))
    with pytest.raises(SpecError, match=r"p.yaml \(profile smoke\): train.num_envs"):
        load_lowlevel_spec(bad, "smoke")


# --------------------------------------------------------------------------- env


def test_env_shapes_and_layout(spec: LowLevelSpec) -> None:
    env = Go2VelocityEnv(spec, 6, seed=3, nthread=1, noise=False)
    obs = env.get_observations()
    assert obs["policy"].shape == (6, POLICY_DIM) == (6, 48)  # Table I: 3 + 3 + 3 + 3 + 12 + 12 + 12
    assert obs["critic"].shape == (6, CRITIC_DIM)
    assert sum(s.stop - s.start for s in OBS_LAYOUT.values()) == POLICY_DIM
    p = obs["policy"].numpy()
    assert p[:, OBS_LAYOUT["projected_gravity"]] == pytest.approx(np.tile([0, 0, -1], (6, 1)), abs=1e-6)
    assert p[:, OBS_LAYOUT["joint_pos"]] == pytest.approx(0.0, abs=1e-6)  # standing angles
    assert p[:, OBS_LAYOUT["command"]] == pytest.approx(env.command, abs=1e-6)
    assert np.abs(p[:, OBS_LAYOUT["prev_action"]]).max() == 0
    obs, rew, dones, extras = env.step(torch.full((6, 12), 0.3))
    assert rew.shape == (6,) and rew.dtype == torch.float32 and dones.shape == (6,)
    assert obs["policy"][:, OBS_LAYOUT["prev_action"]] == pytest.approx(torch.full((6, 12), 0.3))
    assert extras["time_outs"].dtype == torch.bool and extras["tracking_error"].shape == (6, 3)
    assert set(extras["reward_terms"]) == {k for k, w in spec.rewards.weights.items() if w != 0}
    assert env.num_actions == 12 and env.step_dt == 0.02


def test_base_frame_quantities_match_mujoco(spec: LowLevelSpec) -> None:
    """Base-frame velocities and projected gravity against mj_objectVelocity / xmat of the same state."""
    import mujoco

    env = Go2VelocityEnv(spec, 3, seed=4, nthread=1, noise=False)
    g = torch.Generator().manual_seed(1)
    for _ in range(20):
        obs, *_ = env.step(torch.randn(3, 12, generator=g))
    env._qvel[:, 0:6] = np.random.default_rng(0).normal(size=(3, 6))  # spin and slide the base too
    p = env._observations()["policy"].numpy().astype(np.float64)
    vel = np.zeros(6)
    for i in range(3):
        m = env.batch.get_model(i)
        d = env.batch.get_data(i)
        mujoco.mj_forward(m, d)
        # mjOBJ_XBODY is the body frame (xpos, xmat); mjOBJ_BODY would be the inertial frame
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, env._base, vel, 1)  # local: (ang, lin)
        assert p[i, OBS_LAYOUT["base_ang_vel"]] == pytest.approx(vel[:3], abs=1e-5)
        assert p[i, OBS_LAYOUT["base_lin_vel"]] == pytest.approx(vel[3:], abs=1e-5)
        xmat = d.xmat[env._base].reshape(3, 3)
        assert p[i, OBS_LAYOUT["projected_gravity"]] == pytest.approx(xmat.T @ [0, 0, -1], abs=1e-6)
        assert p[i, OBS_LAYOUT["joint_pos"]] == pytest.approx(d.qpos[7:] - go2.standing_joints(), abs=1e-6)


def test_zero_actions_stand(spec: LowLevelSpec) -> None:
    env = Go2VelocityEnv(spec, 4, seed=0, nthread=1, randomize=False, pushes=False, noise=False)
    heights = []
    for _ in range(150):  # 3 s
        _, _, dones, _ = env.step(torch.zeros(4, 12))
        assert not dones.any()
        heights.append(env._qpos[:, 2].copy())
    heights = np.array(heights)
    assert heights[-1] == pytest.approx(go2.standing_height(), abs=0.01)
    assert np.abs(heights[50:] - heights[-1]).max() < 0.002
    assert tilt(env._qpos).max() < 0.05
    assert env._qpos[:, 7:] == pytest.approx(np.tile(go2.standing_joints(), (4, 1)), abs=0.03)


def test_rewards_finite_and_named_under_random_actions(spec: LowLevelSpec) -> None:
    data = spec.model_dump()
    data["randomization"]["push_interval_s"] = (0.5, 0.5)
    env = Go2VelocityEnv(type(spec).model_validate(data), 16, seed=1, nthread=1)
    g = torch.Generator().manual_seed(0)
    sums = {}
    falls = 0
    for _ in range(100):
        obs, rew, dones, extras = env.step(torch.randn(16, 12, generator=g) * 2.0)
        assert torch.isfinite(rew).all() and torch.isfinite(obs["policy"]).all()
        for name, v in extras["reward_terms"].items():
            assert torch.isfinite(v).all(), name
            sums[name] = sums.get(name, 0.0) + float(v.sum())
        falls += int(extras["fell"].sum())
        assert not (extras["fell"] & extras["time_outs"]).any()
    assert set(sums) <= set(REWARD_TERMS)
    signs = {k: math.copysign(1, w) for k, w in spec.rewards.weights.items() if w}
    for name, total in sums.items():  # penalties are <= 0, bonuses >= 0 (feet_air_time may be either)
        if name != "feet_air_time":
            assert total * signs[name] >= 0, name
    assert sums["action_rate_l2"] < 0 and sums["track_lin_vel_xy_exp"] > 0
    # the randomised parameters are in their ranges and in the batch's per-simulation model
    r = spec.randomization
    assert r.friction[0] <= env.friction.min() and env.friction.max() <= r.friction[1]
    assert r.added_mass[0] <= env.added_mass.min() and env.added_mass.max() <= r.added_mass[1]
    mass = env.batch.expanded("body_mass")[:, env._base]
    assert mass == pytest.approx(env.model.body_mass[env._base] + env.added_mass)
    kp = env.batch.expanded("actuator_gainprm")[:, :, 0]
    assert kp == pytest.approx(spec.control.kp * env.pd_scale[:, None] * np.ones((16, 12)))


def test_commands_timeouts_and_resets(spec: LowLevelSpec) -> None:
    data = spec.model_dump()
    data["timing"]["episode_s"] = 0.4
    data["commands"]["resample_s"] = (0.1, 0.1)
    short = type(spec).model_validate(data)
    env = Go2VelocityEnv(short, 64, seed=2, nthread=1, pushes=False)
    c = short.commands
    seen = []
    for step in range(1, 21):
        _, _, dones, extras = env.step(torch.zeros(64, 12))
        cmd = extras["command"].numpy()
        seen.append(cmd)
        assert (cmd[:, 0] >= c.vx[0] - 1e-6).all() and (cmd[:, 0] <= c.vx[1] + 1e-6).all()
        assert (np.abs(cmd[:, 2]) <= c.wz[1] + 1e-6).all()
        moving = np.hypot(cmd[:, 0], cmd[:, 1])
        assert ((moving == 0) | (moving >= c.zero_below - 1e-6)).all()
        if step == 20:
            assert extras["time_outs"].all() and dones.all()
            assert (extras["episode_length"] == 20).all()
        else:
            assert not dones.any()
    seen = np.array(seen)  # (20 steps, 64 envs, 3)
    assert (np.diff(seen, axis=0) != 0).any(axis=2).any(axis=0).mean() > 0.9  # redrawn every 0.1 s
    standing = (seen == 0).all(axis=2).mean()
    assert 0.03 < standing < 0.2  # standing_fraction 0.1
    assert (seen[..., :2] == 0).all(axis=2).mean() > standing  # plus the small (vx, vy) set to zero


# --------------------------------------------------------------------------- training


def test_short_training_improves_tracking(tmp_path: Path) -> None:
    spec = load_lowlevel("go2", "smoke", PROBE)
    rows: list[dict[str, float]] = []
    result = train_lowlevel(spec, tmp_path, progress=lambda i, m: rows.append(m), nthread=1)
    assert result.iterations == 40 and len(rows) == 40
    rms = np.array([m["tracking/rms_vx"] for m in rows])
    track = np.array([m["reward/track_lin_vel_xy_exp"] for m in rows])
    assert rms[-5:].mean() < rms[:5].mean() - 0.1, rms.round(3)
    assert track[-5:].mean() > 2.0 * track[:5].mean(), track.round(4)
    for m in rows:
        assert all(math.isfinite(v) for v in m.values())
        assert {
            "reward/total",
            "tracking/rms_vy",
            "tracking/rms_wz",
            "train/fall_per_step",
            "policy/action_std",
        } <= set(m)
    assert any("episode/length_s" in m for m in rows)


def test_checkpoint_resume_is_bit_identical(tmp_path: Path) -> None:
    four = load_lowlevel("go2", "smoke", {**TINY, "train.iterations": 4, "train.checkpoint_interval": 2})
    two = load_lowlevel("go2", "smoke", {**TINY, "train.iterations": 2, "train.checkpoint_interval": 2})
    straight: list = []
    a = LowLevelTrainer(four, tmp_path / "a", progress=lambda i, m: straight.append(m), nthread=1)
    a.train()
    resumed: list = []
    LowLevelTrainer(two, tmp_path / "b", progress=lambda i, m: resumed.append(m), nthread=1).train()
    b = LowLevelTrainer(four, tmp_path / "b", progress=lambda i, m: resumed.append(m), nthread=1)
    b.train()
    assert b.iteration == 4 and len(resumed) == 4
    for x, y in zip(
        a.alg.get_policy().state_dict().values(), b.alg.get_policy().state_dict().values(), strict=True
    ):
        assert torch.equal(x, y)
    drop = ("perf/", "policy/learning_rate")
    strip = [{k: v for k, v in m.items() if not k.startswith(drop)} for m in straight]
    assert strip == [{k: v for k, v in m.items() if not k.startswith(drop)} for m in resumed]
    with pytest.raises(ValueError, match="belongs to low-level run"):
        LowLevelTrainer(load_lowlevel("go2", "smoke", {**TINY, "seed": 5}), tmp_path / "a", nthread=1).train()


def test_torchscript_export_equals_the_actor(tmp_path: Path, spec: LowLevelSpec) -> None:
    result = train_lowlevel(spec, tmp_path, nthread=1)
    trainer = LowLevelTrainer(spec, tmp_path, nthread=1)
    trainer.load(result.checkpoint)
    scripted = torch.jit.load(str(result.policy))
    env = Go2VelocityEnv(spec, 16, seed=9, nthread=1)
    obs = env.get_observations()
    for _ in range(3):
        obs, *_ = env.step(torch.randn(16, 12))
    with torch.inference_mode():
        expected = trainer.alg.get_policy()(obs)
        got = scripted(obs["policy"])
    assert got.shape == (16, 12)
    assert torch.allclose(got, expected, atol=1e-6)
    assert (
        trainer.alg.get_policy().obs_normalizer.count > 0
    )  # normalisation statistics were learnt, and exported
    assert not torch.allclose(scripted.obs_normalizer(obs["policy"]), obs["policy"])


def test_evaluate_reports_rms_per_axis_and_fall_rate(spec: LowLevelSpec) -> None:
    def still(obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], 12)

    ev = evaluate_lowlevel(still, spec, episodes=6, seconds=2.0, num_envs=4, nthread=1)
    assert set(ev.rms) == set(ev.command_rms) == {"vx", "vy", "wz"}
    assert 0.0 <= ev.fall_rate <= 1.0 and ev.episodes == 6 and ev.fall_rate == 0.0
    for axis in ev.rms:  # standing still, the tracking error is the command itself (up to sway)
        assert ev.rms[axis] == pytest.approx(ev.command_rms[axis], abs=0.05)
    assert ev.command_rms["vx"] > 0.2

    def flail(obs: torch.Tensor) -> torch.Tensor:
        return 30.0 * torch.sin(7.0 * obs[:, 24:36])

    bad = evaluate_lowlevel(flail, spec, episodes=4, seconds=4.0, nthread=1)
    assert 0.0 <= bad.fall_rate <= 1.0
    assert set(bad.metrics()) >= {"eval/rms_vx", "eval/fall_rate"}
    with pytest.raises(ValueError, match="multiple of control_dt"):
        evaluate_lowlevel(still, spec, episodes=1, seconds=0.013)


# --------------------------------------------------------------------------- MLflow


def test_mlflow_sink_and_model_registry(tmp_path: Path, monkeypatch, spec: LowLevelSpec) -> None:
    use_store(tmp_path, monkeypatch)
    from caiman.lowlevel.train import MlflowLowLevelSink
    from caiman.orchestrate.lowlevel_policy import load_lowlevel_policy
    from caiman.track.models import register_version, resolve_lowlevel
    from caiman.track.store import client

    sink = MlflowLowLevelSink.open(spec)
    result = train_lowlevel(spec, tmp_path / "work", sink=sink, nthread=1)
    c = client()
    history = c.get_metric_history(sink.run_id, "tracking/rms_vx")
    assert [m.step for m in history] == [1, 2]
    assert c.get_run(sink.run_id).info.status == "FINISHED"
    # a smoke-profile policy is a version of lowlevel-go2-smoke, and lowlevel-go2 does not exist
    mv = c.get_model_version_by_alias("lowlevel-go2-smoke", f"seed{spec.seed}")
    assert str(mv.version) == "1" and mv.run_id == sink.run_id
    assert c.search_model_versions("name = 'lowlevel-go2'") == []
    version, path = resolve_lowlevel("go2", profile="smoke")
    assert version == "1" and path.is_file()
    x = torch.randn(5, 48)
    assert torch.equal(torch.jit.load(str(path))(x), torch.jit.load(str(result.policy))(x))
    # the same spec again finds its run, resumes (nothing to do) and registers no second version
    again = MlflowLowLevelSink.open(spec)
    assert again.run_id == sink.run_id
    train_lowlevel(spec, tmp_path / "work", sink=again, nthread=1)
    assert len(c.search_model_versions("name = 'lowlevel-go2-smoke'")) == 1
    with pytest.raises(SpecError, match=r"lowlevel-go2-smoke@seed9"):
        resolve_lowlevel("go2", "seed9", "smoke")
    # a store written before the names were profile-scoped holds the smoke version as lowlevel-go2:
    # the default lookup skips it, and an alias naming it is refused
    tags = {"caiman.hash": spec.hash, "caiman.seed": "0", "caiman.profile": "smoke"}
    assert register_version(c, sink.run_id, "lowlevel-go2", "policy", tags, 0, "old") == "1"
    with pytest.raises(SpecError, match=r"no registered model lowlevel-go2@latest.*--profile P"):
        resolve_lowlevel("go2")
    with pytest.raises(SpecError, match=r"no low-level policy: CAIMAN_LOWLEVEL_POLICY is not set"):
        load_lowlevel_policy()
    with pytest.raises(SpecError, match=r"lowlevel-go2@seed0 is version 1 with caiman.profile='smoke'"):
        resolve_lowlevel("go2", "seed0")


# --------------------------------------------------------------------------- profiles apart


@pytest.fixture(scope="module")
def two_profiles(tmp_path_factory, spec: LowLevelSpec) -> Path:
    """A store holding a tiny default-profile LL policy (lowlevel-go2) and, trained after it (the
    newest), a tiny smoke-profile one: the README's `caiman lowlevel train --profile smoke` on top of
    the shipped policy. Returns the store's folder (policies in work-default/, work-smoke/)."""
    from caiman.lowlevel.train import MlflowLowLevelSink

    folder = tmp_path_factory.mktemp("two-profiles")
    default = load_lowlevel("go2", None, {**TINY, "seed": 1})  # seed 1: other weights than the smoke one's
    assert default.profile == "default" and default.hash != spec.hash
    with pytest.MonkeyPatch.context() as mp:
        use_store(folder, mp)
        for s, work in ((default, "work-default"), (spec, "work-smoke")):
            train_lowlevel(s, folder / work, sink=MlflowLowLevelSink.open(s), nthread=1)
    return folder


def same_policy(a: Path, b: Path) -> bool:
    x = torch.randn(7, 48, generator=torch.Generator().manual_seed(0))
    return torch.equal(torch.jit.load(str(a))(x), torch.jit.load(str(b))(x))


def test_a_smoke_policy_never_becomes_the_go2_default(
    two_profiles: Path, tmp_path: Path, monkeypatch
) -> None:
    """The lookup of a Go2 HL run (no CAIMAN_LOWLEVEL_POLICY) finds the default-profile policy, though
    the smoke one was registered after it; the smoke one is there by its own name."""
    from caiman.orchestrate.lowlevel_policy import load_lowlevel_policy, pin_lowlevel_policy
    from caiman.track.models import resolve_lowlevel

    use_store(two_profiles, monkeypatch, copy=False)
    monkeypatch.delenv("CAIMAN_LOWLEVEL_POLICY", raising=False)
    _, ll_spec, source = load_lowlevel_policy()
    assert source == "lowlevel-go2 version 1" and ll_spec.profile == "default"
    pinned = pin_lowlevel_policy(tmp_path / "pin")  # what a Go2 training run keeps
    assert (tmp_path / "pin" / "source.txt").read_text().strip() == "lowlevel-go2 version 1"
    assert same_policy(pinned, two_profiles / "work-default" / "policy.pt")
    assert not same_policy(pinned, two_profiles / "work-smoke" / "policy.pt")
    version, smoke = resolve_lowlevel("go2", profile="smoke")
    assert version == "1" and same_policy(smoke, two_profiles / "work-smoke" / "policy.pt")


def test_a_report_never_replaces_another_profiles_report(
    two_profiles: Path, tmp_path: Path, monkeypatch, cli
) -> None:
    from caiman.lowlevel.report import write_lowlevel_report

    use_store(two_profiles, monkeypatch, copy=False)
    monkeypatch.chdir(tmp_path)
    rep = tmp_path / "rep"
    short = {"episodes": 2, "seconds": 2.0}
    write_lowlevel_report("go2", rep, **short)  # the default profile's report (the committed one)
    before = {p.name: p.read_bytes() for p in rep.iterdir()}
    assert json.loads(before["spec.json"])["profile"] == "default"
    with pytest.raises(SpecError) as exc:
        write_lowlevel_report("go2", rep, **short, profile="smoke")
    text = str(exc.value)
    assert "\n" not in text and text.startswith(f"--out: {rep} holds the report of a go2 default-profile"), (
        text
    )
    assert "--force" in text and "reports/lowlevel-go2-smoke" in text, text
    assert {p.name: p.read_bytes() for p in rep.iterdir()} == before  # nothing written
    # the same policy again (a fresh evaluation) may replace its own report
    write_lowlevel_report("go2", rep, episodes=3, seconds=2.0)
    assert json.loads((rep / "eval.json").read_text())["evaluation"]["episodes"] == 3
    # --force replaces it
    readme = write_lowlevel_report("go2", rep, **short, profile="smoke", force=True)
    assert json.loads((rep / "spec.json").read_text())["profile"] == "smoke"
    assert readme.read_text().startswith("# lowlevel-go2-smoke version 1\n")
    assert "`caiman lowlevel report --robot go2 --profile smoke --out " in readme.read_text()
    # and the CLI says so in one line, exit code 2, before writing anything
    before = {p.name: p.read_bytes() for p in rep.iterdir()}
    res = cli("lowlevel", "report", "--episodes", "2", "--seconds", "2", "--out", str(rep))
    assert res.code == 2 and len(res.err.strip().splitlines()) == 1, res.err
    assert "holds the report of a go2 smoke-profile policy" in res.err and "--force" in res.err
    assert {p.name: p.read_bytes() for p in rep.iterdir()} == before


def test_a_smoke_report_goes_to_its_own_folder(two_profiles: Path, tmp_path: Path, monkeypatch) -> None:
    from caiman.lowlevel.report import default_report_folder, write_lowlevel_report

    assert default_report_folder("go2") == Path("reports/lowlevel-go2")  # the committed report
    assert default_report_folder("go2", "smoke") == Path("reports/lowlevel-go2-smoke")
    use_store(two_profiles, monkeypatch, copy=False)
    monkeypatch.chdir(tmp_path)
    readme = write_lowlevel_report("go2", None, episodes=2, seconds=2.0, profile="smoke")
    assert readme == Path("reports/lowlevel-go2-smoke/README.md") and readme.is_file()
    assert [p.name for p in (tmp_path / "reports").iterdir()] == ["lowlevel-go2-smoke"]


def test_a_report_is_replaced_only_by_a_policy_no_worse(tmp_path: Path) -> None:
    from caiman.lowlevel.evaluate import LowLevelEval
    from caiman.lowlevel.report import replace_refusal

    def ev(rms: float, fall: float) -> LowLevelEval:
        return LowLevelEval(
            {a: rms for a in ("vx", "vy", "wz")}, {a: 0.5 for a in ("vx", "vy", "wz")}, fall, 8, 2.0
        )

    rep, new = tmp_path / "rep", tmp_path / "new.pt"
    new.write_bytes(b"new policy")
    assert replace_refusal(rep, "go2", "default", new, ev(1.0, 1.0)) is None  # no folder
    rep.mkdir()
    (rep / "README.md").write_text("# my notes\n")
    assert "without a readable spec.json" in replace_refusal(rep, "go2", "default", new)
    (rep / "spec.json").write_text(json.dumps({"robot": "go2", "profile": "default"}))
    (rep / "policy.pt").write_bytes(b"old policy")
    (rep / "eval.json").write_text(json.dumps({"evaluation": {**vars(ev(0.05, 0.0))}}))
    assert replace_refusal(rep, "go2", "default", new) is None  # decided after the evaluation
    reason = replace_refusal(rep, "go2", "default", new, ev(0.5, 0.0))
    assert reason.startswith("holds the report of a better policy (meets 4 of 4 targets"), reason
    assert replace_refusal(rep, "go2", "default", new, ev(0.04, 0.0)) is None
    assert replace_refusal(rep, "go2", "default", rep / "policy.pt", ev(0.5, 0.5)) is None  # same file
    assert "smoke-profile" in replace_refusal(rep, "go2", "smoke", new, ev(0.01, 0.0))
