"""The trainer: exact resume, learning on an easy task, exports."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest
import torch

from caiman.catalog import Catalog
from caiman.learn.trainer import Trainer
from caiman.orchestrate.expand import resolve_single

TIMING = ("perf/",)


class ListSink:
    """A MetricSink keeping everything in memory (the MLflow one is tested in test_track_*)."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, dict[str, float]]] = []
        self.checkpoints: list[int] = []

    def last_step(self) -> int:
        return self.rows[-1][0] if self.rows else -1

    def log_metrics(self, rows):
        self.rows.extend((it, dict(m)) for it, m in rows)

    def log_checkpoint(self, path: Path, iteration: int) -> None:
        assert path.exists()
        self.checkpoints.append(iteration)


class Interrupt(Exception):
    pass


def _strip(rows):
    return [(it, {k: v for k, v in m.items() if not k.startswith(TIMING)}) for it, m in rows]


BOUNDED = {"train.action.bound": "tanh", "train.action.rate_penalty_on": "action"}
PAPER_AT_SMOKE_BUDGET = {
    "train.num_envs": 16,
    "train.eval_interval": 3,
    "train.eval_episodes": 16,
    "train.eval_num_envs": 16,
    "train.checkpoint_interval": 3,
}


@pytest.mark.parametrize(
    ("task", "method", "profile", "sets"),
    [
        ("single_wall", "caiman", "smoke", {}),
        ("single_wall", "rnd_object", "smoke", {}),
        ("single_wall", "caiman", "smoke", {**BOUNDED, "train.policy.obs_normalization": False}),
        # the paper profile's design at a smoke budget: the kinematic prior's CAI, the cart's rolling friction
        ("cart", "cai_kinematic", "paper", PAPER_AT_SMOKE_BUDGET),
    ],
    ids=["caiman", "rnd_object", "caiman-bounded-raw-penalty", "cart-cai_kinematic"],
)
def test_resume_continues_bit_identically(
    tmp_path: Path, catalog: Catalog, task: str, method: str, profile: str, sets: dict
) -> None:
    spec = resolve_single(catalog, task, method, 3, profile, {"train.iterations": 6, **sets})
    full = ListSink()
    Trainer(spec, tmp_path / "a", sink=full, nthread=1).train()

    cut = ListSink()

    def stop_after_four(it, metrics):
        if it == 4:
            raise Interrupt

    with pytest.raises(Interrupt):
        Trainer(spec, tmp_path / "b", sink=cut, nthread=1, progress=stop_after_four).train()
    assert cut.checkpoints == [3]
    resumed = Trainer(spec, tmp_path / "b", sink=cut, nthread=1)
    resumed.train()
    assert [it for it, _ in cut.rows] == [it for it, _ in full.rows] == list(range(0, 7))
    assert _strip(cut.rows) == _strip(full.rows)
    a = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)
    b = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    for key, value in a["alg"]["actor_state_dict"].items():
        assert torch.equal(value, b["alg"]["actor_state_dict"][key]), key


def test_on_eval_sees_every_evaluation_with_the_deterministic_policy(
    tmp_path: Path, catalog: Catalog
) -> None:
    """The hook orchestration renders the evaluation GIFs with (caiman.orchestrate.artifacts); it changes
    nothing the run logs."""
    spec = resolve_single(catalog, "single_object", "heuristics", 0, "smoke", {"train.iterations": 2})
    seen = []

    def on_eval(iteration, result, policy) -> None:
        obs = trainer.env.get_observations()
        seen.append((iteration, result.success_rate, torch.equal(policy(obs), policy(obs))))

    plain, hooked = ListSink(), ListSink()
    Trainer(spec, tmp_path / "a", sink=plain, nthread=1).train()
    trainer = Trainer(spec, tmp_path / "b", sink=hooked, nthread=1, on_eval=on_eval)
    trainer.train()
    rows = dict(hooked.rows)
    assert [(it, rate) for it, rate, _ in seen] == [
        (it, rows[it]["eval/success_rate"]) for it, _ in trainer.evals
    ]
    assert [it for it, _, _ in seen] == [0, 2] and all(same for _, _, same in seen)
    assert _strip(hooked.rows) == _strip(plain.rows)


def test_checkpoint_belongs_to_its_spec(tmp_path: Path, catalog: Catalog) -> None:
    spec = resolve_single(catalog, "single_object", "heuristics", 0, "smoke", {"train.iterations": 3})
    Trainer(spec, tmp_path, nthread=1).train()
    other = resolve_single(catalog, "single_object", "heuristics", 1, "smoke", {"train.iterations": 3})
    with pytest.raises(ValueError, match="belongs to run"):
        Trainer(other, tmp_path, nthread=1).train()


def test_policy_exports_to_torchscript(tmp_path: Path, catalog: Catalog) -> None:
    spec = resolve_single(catalog, "single_wall", "caiman", 0, "smoke", {"train.iterations": 1})
    trainer = Trainer(spec, tmp_path, nthread=1)
    trainer.train()
    path = trainer.export_policy(tmp_path / "policy.pt")
    scripted = torch.jit.load(str(path))
    obs = trainer.env.get_observations()
    torch.testing.assert_close(scripted(obs["policy"]), trainer.policy_fn()(obs))


# An easy single_object variant: the robot starts facing the box, the target is 0.9 m beyond it,
# episodes last 8 s. Learnable in ~200 iterations of 32 envs; a uniform random policy succeeds in
# about 1.4% of episodes (measured over 512). The action handling and PPO are pinned to the first
# reproduction's (unbounded mean, std 1.0, adaptive LR from 1e-3, normalised inputs): this checks that
# the trainer learns, and at this toy budget heuristics learns under them (best 0.39) but not under
# the paper profile's tanh mean with std 0.5 (0.00 at every eval; at the paper budget the profile's
# choices are the better ones, reports/diagnosis/README.md E1-E2c).
EASY = {
    "train.action.bound": "clip",
    "train.ppo.init_noise_std": 1.0,
    "train.ppo.schedule": "adaptive",
    "train.ppo.learning_rate": 1e-3,
    "train.policy.obs_normalization": True,
    "task.target.xy": [2.6, 0.0],
    "task.robot_init": {"x": [0.6, 0.8], "y": [-0.2, 0.2], "yaw": [-0.3, 0.3]},
    "task.object_init": {"x": [1.5, 1.5], "y": [0.0, 0.0], "yaw": [0.0, 0.0]},
    "task.episode_s": 8.0,
    "train.num_envs": 32,
    "train.iterations": 200,
    "train.eval_interval": 50,
    "train.eval_episodes": 64,
    "train.eval_num_envs": 64,
    "train.checkpoint_interval": 200,
}


def _random_policy(limits: torch.Tensor, seed: int):
    g = torch.Generator().manual_seed(seed)

    def act(obs):
        n = obs["policy"].shape[0]
        return (torch.rand(n, 3, generator=g) * 2 - 1) * limits

    return act


def _best_easy_eval(method: str, folder: Path) -> float:
    """The best eval success of `method` trained on EASY (PPO on sparse rewards oscillates)."""
    spec = resolve_single(Catalog([]), "single_object", method, 0, "paper", EASY)
    return max(s for _, s in Trainer(spec, folder, nthread=1).train().evals)


@pytest.mark.slow
def test_caiman_and_heuristics_learn_the_easy_task_a_random_policy_does_not(
    tmp_path: Path, catalog: Catalog
) -> None:
    from caiman.sim.evaluate import evaluate

    # the two trainings in two processes at once: each is single-threaded, and the machine has 2 cores
    methods = ("caiman", "heuristics")
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        bests = pool.map(_best_easy_eval, methods, [tmp_path / m for m in methods])
        finals = dict(zip(methods, bests, strict=True))
    task = resolve_single(catalog, "single_object", "caiman", 0, "paper", EASY).task
    limits = torch.tensor([task.command_limits.vx, task.command_limits.vy, task.command_limits.wz])
    random_success = evaluate(task, _random_policy(limits, 0), 256, 64, seed=5).success_rate
    print(f"best eval success: {finals}, random policy: {random_success:.3f}")
    assert random_success < 0.03
    assert finals["caiman"] >= 0.2 and finals["heuristics"] >= 0.2
