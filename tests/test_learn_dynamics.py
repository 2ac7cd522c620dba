"""Kinematic prior, dynamics models, replay buffer and online training."""

from __future__ import annotations

import math

import pytest
import torch

from caiman.learn.dynamics import (
    DynamicsLearner,
    DynamicsModel,
    ReplayBuffer,
    kinematic_prior,
    load_model,
)
from caiman.spec import DynamicsTrainSpec

DT, EPS_P = 0.2, 0.75


@pytest.fixture(autouse=True)
def one_torch_thread():
    """The fits here are hundreds of small gradient steps: on the loaded 2-core machine two torch
    threads made them ~9x slower than one (174 s against 19 s, measured); no test depends on it."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def make_state(p_r, p_o, v_r=(0.0, 0.0, 0.0), yaw_r=0.0, yaw_o=0.0) -> torch.Tensor:
    s = torch.zeros(12)
    s[0:2], s[2] = torch.tensor(p_r), yaw_r
    s[3:5], s[5] = torch.tensor(p_o), yaw_o
    s[6:9] = torch.tensor(v_r)
    return s


def prior(p_r, p_o, a) -> torch.Tensor:
    return kinematic_prior(make_state(p_r, p_o), torch.tensor(a), DT, EPS_P)


# --------------------------------------------------------------------------- prior


def test_prior_moves_along_d_when_pushing_in_range():
    assert torch.allclose(prior((0.0, 0.0), (0.5, 0.0), (1.0, 0.0, 0.3)), torch.tensor([0.7, 0.0]))
    # d = (0.6, 0.8), a.d = 0.6 + 0.4 = 1: p_o + 0.2 * d
    out = prior((1.0, 1.0), (1.3, 1.4), (1.0, 0.5, 0.0))
    assert torch.allclose(out, torch.tensor([1.42, 1.56]), atol=1e-6)
    # only the component along d counts: a = (1, 1) against d = (1, 0) moves by dt * 1 along x
    assert torch.allclose(prior((0.0, 0.0), (0.5, 0.0), (1.0, 1.0, 0.0)), torch.tensor([0.7, 0.0]))


@pytest.mark.parametrize(
    "p_r, p_o, a",
    [
        ((0.0, 0.0), (0.5, 0.0), (-1.0, 0.0, 0.0)),  # moving away
        ((0.0, 0.0), (0.5, 0.0), (0.0, 1.0, 0.0)),  # perpendicular: a.d = 0 is not > 0
        ((0.0, 0.0), (0.8, 0.0), (1.0, 0.0, 0.0)),  # out of range
        ((0.0, 0.0), (0.7500001, 0.0), (1.0, 0.0, 0.0)),  # just beyond eps_p
        ((1.0, 2.0), (1.0, 2.0), (1.0, 1.0, 0.0)),  # coincident: no direction, no NaN
    ],
)
def test_prior_leaves_object_in_place(p_r, p_o, a):
    out = prior(p_r, p_o, a)
    assert torch.isfinite(out).all()
    assert torch.equal(out, torch.tensor(p_o))


def test_prior_at_exactly_eps_p_pushes():
    assert torch.allclose(prior((0.0, 0.0), (0.75, 0.0), (0.5, 0.0, 0.0)), torch.tensor([0.85, 0.0]))


def test_prior_is_batched_and_broadcasts():
    g = torch.Generator().manual_seed(0)
    state = torch.randn(4, 1, 12, generator=g)
    action = torch.randn(4, 5, 3, generator=g)
    out = kinematic_prior(state, action, DT, EPS_P)
    assert out.shape == (4, 5, 2)
    for i in range(4):
        for k in range(5):
            assert torch.allclose(out[i, k], kinematic_prior(state[i, 0], action[i, k], DT, EPS_P))


def test_kinematic_model_is_the_prior_without_parameters():
    model = DynamicsModel("kinematic", DT, EPS_P)
    assert not list(model.parameters())
    g = torch.Generator().manual_seed(1)
    s, a = torch.randn(64, 12, generator=g), torch.randn(64, 3, generator=g)
    assert torch.equal(model(s, a), kinematic_prior(s, a, DT, EPS_P))


def test_fresh_residual_equals_prior_and_fresh_learned_predicts_no_motion():
    g = torch.Generator().manual_seed(2)
    s, a = torch.randn(64, 12, generator=g), torch.randn(64, 3, generator=g)
    assert torch.equal(DynamicsModel("residual", DT, EPS_P)(s, a), kinematic_prior(s, a, DT, EPS_P))
    assert torch.equal(DynamicsModel("learned", DT, EPS_P)(s, a), s[:, 3:5])


# --------------------------------------------------------------------------- data for fitting


def contact_batch(n: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """States with the robot around the object (half of them within eps_p) and velocities near it."""
    s = torch.zeros(n, 12)
    s[:, 3:5] = 4 * torch.rand(n, 2, generator=g) - 2
    ang = 2 * math.pi * torch.rand(n, generator=g)
    dist = 0.4 + 0.8 * torch.rand(n, generator=g)
    s[:, 0] = s[:, 3] - dist * torch.cos(ang)
    s[:, 1] = s[:, 4] - dist * torch.sin(ang)
    s[:, 2] = math.pi * (2 * torch.rand(n, generator=g) - 1)
    s[:, 5] = math.pi * (2 * torch.rand(n, generator=g) - 1)
    s[:, 6:9] = torch.randn(n, 3, generator=g) * torch.tensor([0.5, 0.5, 0.5])
    a = s[:, 6:9] + (2 * torch.rand(n, 3, generator=g) - 1) * torch.tensor([0.3, 0.3, 0.4])
    return s, a


def synthetic_residual(s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """A smooth known residual (m): friction-like slow-down plus a position-dependent drift."""
    return DT * torch.stack(
        (0.3 * torch.sin(s[:, 3]) - 0.2 * a[:, 0], 0.2 * torch.cos(s[:, 4]) * a[:, 1]), -1
    )


def fit(
    kind: str, target_fn, steps: int = 80
) -> tuple[DynamicsLearner, dict, dict, torch.Tensor, torch.Tensor]:
    spec = DynamicsTrainSpec(
        hidden_dims=[64, 64],
        batch_size=256,
        updates_per_iteration=10,
        buffer_size=20_000,
        warmup_transitions=256,
    )
    learner = DynamicsLearner(kind, spec, DT, EPS_P, seed=0)
    g = torch.Generator().manual_seed(3)
    s, a = contact_batch(20_000, g)
    learner.add(s, a, target_fn(s, a))
    first = learner.update()
    for _ in range(steps - 1):
        last = learner.update()
    s_test, a_test = contact_batch(2000, g)
    return learner, first, last, learner.model(s_test, a_test).detach(), target_fn(s_test, a_test)


def test_residual_learns_known_residual():
    def target(s, a):
        return kinematic_prior(s, a, DT, EPS_P) + synthetic_residual(s, a)

    _, first, last, pred, truth = fit("residual", target)
    assert last["dynamics/loss"] < first["dynamics/loss"] / 10
    assert last["dynamics/loss"] < last["dynamics/prior_loss"] / 10
    residual_rms = (
        synthetic_residual(*contact_batch(2000, torch.Generator().manual_seed(4))).square().mean().sqrt()
    )
    assert (pred - truth).square().mean().sqrt() < 0.25 * residual_rms


def test_learned_kind_fits_smooth_dynamics():
    def target(s, a):
        return s[:, 3:5] + DT * torch.stack(
            (0.6 * a[:, 0] * torch.cos(s[:, 5]), 0.4 * torch.sin(s[:, 3]) + 0.3 * a[:, 1]), -1
        )

    _, first, last, pred, truth = fit("learned", target)
    assert last["dynamics/loss"] < first["dynamics/loss"] / 10
    assert (pred - truth).square().sum(-1).mean() < 0.1 * (truth - truth.mean(0)).square().sum(-1).mean()


def test_kinematic_learner_reports_mse_and_trains_nothing():
    spec = DynamicsTrainSpec(batch_size=128, warmup_transitions=100, buffer_size=1000)
    learner = DynamicsLearner("kinematic", spec, DT, EPS_P, seed=0)
    s, a = contact_batch(50, torch.Generator().manual_seed(5))
    learner.add(s, a, kinematic_prior(s, a, DT, EPS_P))
    assert learner.update() == {"dynamics/buffer": 50.0}  # still warming up
    learner.add(s, a, kinematic_prior(s, a, DT, EPS_P) + 0.1)
    m = learner.update()
    assert m["dynamics/buffer"] == 100.0
    assert 0 < m["dynamics/loss"] == pytest.approx(m["dynamics/prior_loss"])


# --------------------------------------------------------------------------- buffer and persistence


def test_replay_buffer_wraps_and_keeps_the_newest():
    buf = ReplayBuffer(5)
    for start in (0, 3, 6):
        x = torch.arange(start, start + 3, dtype=torch.float32)
        buf.add(x[:, None].expand(3, 12), x[:, None].expand(3, 3), x[:, None].expand(3, 2))
    assert len(buf) == 5
    assert sorted(buf.state[:, 0].tolist()) == [4.0, 5.0, 6.0, 7.0, 8.0]
    s, a, n = buf.sample(100, torch.Generator().manual_seed(0))
    assert set(s[:, 0].tolist()) <= {4.0, 5.0, 6.0, 7.0, 8.0}
    assert torch.equal(s[:, 0], a[:, 0]) and torch.equal(s[:, 0], n[:, 0])


def test_empty_batches_are_ignored():
    learner = DynamicsLearner("residual", DynamicsTrainSpec(), DT, EPS_P, seed=0)
    learner.add(torch.zeros(0, 12), torch.zeros(0, 3), torch.zeros(0, 2))
    assert len(learner.buffer) == 0
    assert all(torch.isfinite(v).all() for v in learner.model.state_dict().values())


def _learner(kind: str = "residual") -> DynamicsLearner:
    spec = DynamicsTrainSpec(
        hidden_dims=[32, 32], batch_size=64, updates_per_iteration=3, buffer_size=500, warmup_transitions=100
    )
    return DynamicsLearner(kind, spec, DT, EPS_P, seed=7)


def _feed(learner: DynamicsLearner, g: torch.Generator, n: int = 120) -> None:
    s, a = contact_batch(n, g)
    with torch.inference_mode():  # as in the trainer's rollout
        learner.add(s, a, kinematic_prior(s, a, DT, EPS_P) + synthetic_residual(s, a))


def test_state_dict_resume_is_bit_identical(tmp_path):
    a = _learner()
    g = torch.Generator().manual_seed(8)
    for _ in range(6):  # wraps the 500-transition buffer
        _feed(a, g)
        a.update()
    torch.save(a.state_dict(), tmp_path / "ckpt.pt")
    b = _learner()
    b.load_state_dict(torch.load(tmp_path / "ckpt.pt", weights_only=False))
    ga, gb = torch.Generator().manual_seed(9), torch.Generator().manual_seed(9)
    for _ in range(3):
        _feed(a, ga)
        _feed(b, gb)
        assert a.update() == b.update()
    for pa, pb in zip(a.model.state_dict().values(), b.model.state_dict().values(), strict=True):
        assert torch.equal(pa, pb)


def test_save_and_load_model_into_a_fresh_model(tmp_path):
    a = _learner()
    g = torch.Generator().manual_seed(10)
    for _ in range(3):
        _feed(a, g)
        a.update()
    a.save_model(tmp_path / "residual.pt")
    s, act = contact_batch(200, torch.Generator().manual_seed(11))
    expected = a.model(s, act)

    b = _learner()  # a new task's learner: same kind and sizes
    b.load_model(tmp_path / "residual.pt")
    assert torch.equal(b.model(s, act), expected)
    assert torch.equal(load_model(tmp_path / "residual.pt")(s, act), expected)
    with pytest.raises(ValueError, match="kind"):
        _learner("learned").load_model(tmp_path / "residual.pt")


def test_factored_first_layer_equals_the_plain_mlp() -> None:
    """The split first layer (state part once per state) computes the same function as the MLP on the
    normalised concatenation, for broadcast CAI shapes (N, 1, 12) x (N, K, 3)."""
    from caiman.learn.dynamics import _features

    torch.manual_seed(0)
    for kind in ("residual", "learned"):
        model = DynamicsModel(kind, dt=0.2, eps_p=0.75)
        for p in model.mlp.parameters():
            torch.nn.init.normal_(p, std=0.3)
        state, action = torch.randn(256, 12), torch.randn(256, 3)
        model.update_normalization(state, action)
        s, a = torch.randn(8, 1, 12), torch.randn(8, 16, 3)
        se = s.expand(8, 16, 12)
        prior = kinematic_prior(se, a, 0.2, 0.75) - se[..., 3:5]
        x = _features(se, a)
        if kind == "residual":
            x = torch.cat((x, prior / 0.2), -1)
        plain = 0.2 * model.mlp(model.normalizer(x)) + (prior if kind == "residual" else 0.0)
        torch.testing.assert_close(model.displacement(s, a), plain, rtol=1e-5, atol=1e-6)
