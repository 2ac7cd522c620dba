"""The HL action's spec fields: a tanh-bounded Gaussian mean, the action-rate penalty on the raw
action, observation normalisation off; and that their legacy values keep old runs' hashes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from rsl_rl.modules.distribution import GaussianDistribution

from caiman.catalog import Catalog
from caiman.learn.distribution import BoundedGaussianDistribution
from caiman.learn.trainer import Trainer
from caiman.orchestrate.expand import resolve_single

from .test_trainer import ListSink

LIMITS = [1.0, 0.6, 1.2]


def test_bounded_mean_stays_inside_the_limits_and_is_the_identity_near_zero() -> None:
    dist = BoundedGaussianDistribution(3, init_std=0.5, bound=LIMITS)
    out = torch.tensor([[100.0, -100.0, 3.0], [1e-3, -1e-3, 0.0]])
    dist.update(out)
    assert (dist.mean.abs() <= torch.tensor(LIMITS)).all()  # tanh(100) is 1.0 in float32
    assert torch.allclose(dist.mean[1], out[1], atol=1e-6)
    assert torch.allclose(dist.std, torch.full((2, 3), 0.5))
    export = torch.jit.script(dist.as_deterministic_output_module())
    assert torch.equal(export(out), dist.deterministic_output(out))


def test_unbounded_is_rsl_rls_gaussian_exactly() -> None:
    ours, theirs = BoundedGaussianDistribution(3), GaussianDistribution(3)
    out = torch.randn(5, 3) * 4
    ours.update(out), theirs.update(out)
    assert torch.equal(ours.mean, theirs.mean) and torch.equal(ours.std, theirs.std)
    assert ours.state_dict().keys() == theirs.state_dict().keys()  # checkpoints keep their keys


def test_legacy_values_keep_the_hash_and_new_ones_change_it(catalog: Catalog) -> None:
    base = resolve_single(catalog, "single_object", "caiman", 0, "smoke")
    same = resolve_single(
        catalog,
        "single_object",
        "caiman",
        0,
        "smoke",
        {
            "train.action.bound": "clip",
            "train.action.rate_penalty_on": "command",
            "train.policy.obs_normalization": True,
        },
    )
    assert same.hash == base.hash
    for key, value in [
        ("train.action.bound", "tanh"),
        ("train.action.rate_penalty_on", "action"),
        ("train.policy.obs_normalization", False),
    ]:
        assert resolve_single(catalog, "single_object", "caiman", 0, "smoke", {key: value}).hash != base.hash


def _train(catalog: Catalog, folder: Path, sets: dict) -> tuple[Trainer, dict[int, dict[str, float]]]:
    spec = resolve_single(catalog, "single_object", "heuristics", 0, "smoke", {"train.iterations": 2, **sets})
    sink = ListSink()
    trainer = Trainer(spec, folder, sink=sink, nthread=1)
    trainer.train()
    return trainer, dict(sink.rows)


def test_penalty_on_the_raw_action_sees_what_clipping_hides(tmp_path: Path, catalog: Catalog) -> None:
    """Same seed, same first rollout: clipping is non-expansive, so the penalty on the clipped
    command is smaller than on the raw samples whenever a sample leaves the limits (std 1.0 does)."""
    first = {}
    for on in ("command", "action"):
        first[on] = _train(catalog, tmp_path / on, {"train.action.rate_penalty_on": on})[1][1]
    assert first["action"]["reward/action_rate"] < first["command"]["reward/action_rate"] < 0
    assert first["action"]["train/command_saturation"] == first["command"]["train/command_saturation"] > 0.1


@pytest.mark.parametrize("bound", ["clip", "tanh"])
def test_saturation_is_logged_and_the_bounded_policy_exports_inside_the_limits(
    tmp_path: Path, catalog: Catalog, bound: str
) -> None:
    trainer, rows = _train(
        catalog, tmp_path, {"train.action.bound": bound, "train.policy.obs_normalization": False}
    )
    assert (
        0.0 <= rows[2]["eval/command_saturation"] <= 1.0 and 0.0 <= rows[1]["train/command_saturation"] <= 1.0
    )
    policy = torch.jit.load(str(trainer.export_policy(tmp_path / "policy.pt")))
    out = policy(torch.randn(64, trainer.obs["policy"].shape[1]) * 50)
    inside = (out.abs() <= torch.tensor(LIMITS)).all()
    assert bool(inside) == (bound == "tanh")
    assert isinstance(trainer.alg.get_policy().obs_normalizer, torch.nn.Identity)  # normalisation off


def test_dynamics_output_init_default_gives_a_nonzero_cai_from_the_start(catalog: Catalog) -> None:
    """CAI-learned's zero-initialised head predicts no motion, so its CAI is exactly 0 at the start
    (the starvation the diagnosis measured); `output_init: default` starts it random, and seeded."""
    from caiman.learn.dynamics import DynamicsLearner
    from caiman.learn.influence import CAIEstimator

    cai = {}
    for init in ("zero", "default", "default-again"):
        torch.manual_seed(0)
        spec = resolve_single(
            catalog,
            "single_object",
            "cai_learned",
            0,
            "smoke",
            {"train.dynamics.output_init": init.split("-")[0]},
        )
        learner = DynamicsLearner("learned", spec.train.dynamics, dt=0.2, eps_p=0.75, seed=0)
        estimator = CAIEstimator(learner.model, K=8, deviation=(0.3, 0.3, 0.4), sigma=0.5, seed=0)
        state = torch.zeros(4, 12)
        state[:, 3] = 0.6  # the object 0.6 m ahead of the robot
        cai[init] = estimator(state)
    assert torch.equal(cai["zero"], torch.zeros(4))
    assert (cai["default"] > 0).all() and torch.equal(cai["default"], cai["default-again"])
