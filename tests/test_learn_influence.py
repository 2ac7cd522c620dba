"""The closed-form CAI, its bounds against a Monte-Carlo KL, and the estimator on the prior."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from caiman.learn.dynamics import DynamicsModel, _state_features
from caiman.learn.influence import (
    CAIEstimator,
    adaptive_weight,
    cai_bounds,
    cai_closed_form,
    sample_achievable,
)

DEV = (0.3, 0.3, 0.4)


def pushing_states(n: int, distance: float, speed: float, g: torch.Generator) -> torch.Tensor:
    """Robot `distance` behind the object, moving toward it at `speed`, random headings and places."""
    ang = 2 * math.pi * torch.rand(n, generator=g)
    d = torch.stack((torch.cos(ang), torch.sin(ang)), -1)
    s = torch.zeros(n, 12)
    s[:, 3:5] = 3 * torch.randn(n, 2, generator=g)
    s[:, 0:2] = s[:, 3:5] - distance * d
    s[:, 2] = ang
    s[:, 6:8] = speed * d
    return s


def estimator(sigma: float, seed: int = 0) -> CAIEstimator:
    return CAIEstimator(DynamicsModel("kinematic", 0.2, 0.75), K=64, deviation=DEV, sigma=sigma, seed=seed)


def mc_kl(
    means: torch.Tensor, sigma: float, samples: int, g: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Monte-Carlo KL(N_i || (1/K) sum_k N_k) per component and its standard error: (K, d) -> 2 x (K,)."""
    K, d = means.shape
    x = means[:, None, :] + sigma * torch.randn(K, samples, d, generator=g, dtype=means.dtype)
    sq = (x[:, :, None, :] - means[None, None, :, :]).square().sum(-1)  # (K, M, K)
    own = -sq.diagonal(dim1=0, dim2=2).T / (2 * sigma**2)  # log N_i(x) up to the shared constant
    mix = torch.logsumexp(-sq / (2 * sigma**2), dim=-1) - math.log(K)
    values = own - mix
    return values.mean(-1), values.std(-1) / math.sqrt(samples)


def test_sample_achievable_is_uniform_in_the_box():
    v = torch.tensor([[0.5, -0.2, 0.1], [0.0, 0.0, 0.0]])
    a = sample_achievable(v, 5000, DEV, torch.Generator().manual_seed(0))
    assert a.shape == (2, 5000, 3)
    dev = torch.tensor(DEV)
    assert ((a - v[:, None]).abs() <= dev).all()
    assert torch.allclose((a - v[:, None]).mean(1), torch.zeros(3), atol=0.02)
    assert torch.allclose((a - v[:, None]).var(1), (dev**2 / 3).expand(2, 3), rtol=0.05)


def test_identical_means_give_zero():
    means = torch.full((3, 64, 2), 2.5)
    assert torch.equal(cai_closed_form(means, 0.05), torch.zeros(3))


def test_cai_is_zero_far_from_the_object_with_the_prior():
    s = pushing_states(32, distance=2.0, speed=0.5, g=torch.Generator().manual_seed(1))
    assert torch.equal(estimator(0.05)(s), torch.zeros(32))


@pytest.mark.parametrize("sigma, low, high", [(0.05, 0.1, 0.3), (1.6, 1e-4, 4e-4)])
def test_cai_rises_in_contact(sigma, low, high):
    s = pushing_states(64, distance=0.625, speed=0.5, g=torch.Generator().manual_seed(2))
    r = estimator(sigma)(s)
    assert (r > 0).all()
    assert low < r.mean() < high


def test_closed_form_lies_between_bounds_and_brackets_monte_carlo_kl():
    g = torch.Generator().manual_seed(3)
    sigma = 0.5
    for spread in (0.3, 1.0, 3.0):  # in units of sigma: L is 0, small, and large
        means = spread * sigma * torch.randn(1, 12, 2, generator=g, dtype=torch.float64)
        upper, lower = cai_bounds(means, sigma)
        r = cai_closed_form(means, sigma)
        assert (lower <= upper).all()
        assert lower.mean() <= r <= upper.mean()
        kl, se = mc_kl(means[0], sigma, 4000, g)
        assert (kl >= lower[0] - 4 * se).all() and (kl <= upper[0] + 4 * se).all()
        se_mean = se.square().mean().sqrt() / math.sqrt(len(se))
        assert lower.mean() - 4 * se_mean <= kl.mean() <= upper.mean() + 4 * se_mean


def test_small_spread_matches_trace_of_covariance_in_float32():
    g = torch.Generator().manual_seed(4)
    sigma = 1.6
    means = 4.0 + 0.01 * torch.randn(8, 64, 2, generator=g)
    centred = means.double() - means.double().mean(1, keepdim=True)
    trace = centred.square().sum(-1).mean(-1)  # tr(Cov) with the 1/K normalisation
    r = cai_closed_form(means, sigma)
    assert r.dtype == torch.float32
    assert torch.allclose(r.double(), trace / (2 * sigma**2), rtol=1e-3)


@pytest.mark.parametrize("sigma", [0.05, 1.6])
def test_float32_matches_float64_on_contact_displacements(sigma):
    s = pushing_states(128, distance=0.625, speed=0.5, g=torch.Generator().manual_seed(5))
    actions = sample_achievable(s[:, 6:9], 64, DEV, torch.Generator().manual_seed(6))
    disp = DynamicsModel("kinematic", 0.2, 0.75).displacement(s[:, None], actions)
    r32, r64 = cai_closed_form(disp, sigma), cai_closed_form(disp.double(), sigma)
    assert torch.allclose(r32.double(), r64, rtol=1e-5, atol=0)


def test_estimator_is_reproducible_and_resumes():
    s = pushing_states(16, distance=0.625, speed=0.5, g=torch.Generator().manual_seed(7))
    a, b = estimator(1.6, seed=11), estimator(1.6, seed=11)
    assert torch.equal(a(s), b(s))
    a(s)
    b.load_state_dict(a.state_dict())
    assert torch.equal(a(s), b(s))
    assert not torch.equal(a(s), estimator(1.6, seed=12)(s))


def test_estimator_works_under_inference_mode_with_a_residual_model():
    model = DynamicsModel("residual", 0.2, 0.75, hidden_dims=[16, 16])
    est = CAIEstimator(model, K=8, deviation=DEV, sigma=1.6, seed=0)
    s = pushing_states(4, distance=0.625, speed=0.5, g=torch.Generator().manual_seed(8))
    with torch.inference_mode():
        r = est(s)
    assert r.shape == (4,) and (r > 0).all()


def test_adaptive_weight():
    r = torch.tensor([0.0, 12e-5, 13.5e-5])
    assert torch.allclose(adaptive_weight(r, 40.0, 12e-5, 1.5e-6), torch.tensor([40.0, 40.0, 50.0]))


# --------------------------------------------------------------------------- fast path = reference


def reference_cai(
    model: DynamicsModel, state: torch.Tensor, actions: torch.Tensor, sigma: float
) -> torch.Tensor:
    """The straightforward estimate (the code before issue 20): the whole batch at once, the prior on
    the state expanded to every action, out-of-place ops, r = mean_i (U_i + L_i) / 2."""
    n, k = actions.shape[:2]
    se = state[:, None, :].expand(n, k, 12)
    delta = se[..., 3:5] - se[..., 0:2]
    dist = torch.linalg.vector_norm(delta, dim=-1, keepdim=True)
    d = delta / dist.clamp_min(torch.finfo(delta.dtype).tiny)
    speed = (actions[..., 0:2] * d).sum(dim=-1, keepdim=True)
    prior = torch.where((dist <= model.eps_p) & (speed > 0), model.dt * speed * d, torch.zeros_like(d))
    means = prior
    if model.mlp is not None:
        xs = _state_features(state[:, None, :])
        ns = xs.shape[-1]
        norm = model.normalizer
        mean, std = norm._mean.squeeze(0), norm._std.squeeze(0) + norm.eps
        part = actions if model.kind == "learned" else torch.cat((actions, prior / model.dt), -1)
        xa = (part - mean[ns:]) / std[ns:]
        first, *rest = list(model.mlp)
        h = F.linear((xs - mean[:ns]) / std[:ns], first.weight[:, :ns], first.bias) + F.linear(
            xa, first.weight[:, ns:]
        )
        for layer in rest:
            h = layer(h)
        means = model.dt * h if model.kind == "learned" else prior + model.dt * h
    return reference_closed_form(means, sigma)[0]


def reference_closed_form(means: torch.Tensor, sigma: float) -> tuple[torch.Tensor, torch.Tensor]:
    """r_CAI and the lower bounds L, computed as written, on the whole batch: (N, K, 2) -> (N,), (N, K)."""
    x = means - means.mean(dim=1, keepdim=True)
    sq = x.square().sum(-1)
    dsq = torch.baddbmm(sq[:, :, None] + sq[:, None, :], x, x.transpose(1, 2), alpha=-2.0).clamp_min(0.0)
    upper = -torch.log1p(torch.expm1(dsq * -(1 / (2 * sigma**2))).mean(dim=-1))
    nlme = -torch.log1p(torch.expm1(dsq * -(1 / (4 * sigma**2))).mean(dim=-1))
    lower = (0.5 * 2 * (math.log(2) - 1) + nlme).clamp_min(0)
    return 0.5 * (upper + lower).mean(dim=-1), lower


def mixed_states(n: int, g: torch.Generator) -> torch.Tensor:
    """Robots in contact, at exactly eps_p = 0.75 (half of them one float32 step beyond), and far from the
    object, with noisy velocities and headings: (n, 12), n divisible by 6."""
    m = n // 6
    near = [pushing_states(m, dist, 0.4, g) for dist in (0.45, 0.6, 0.7)]
    edge = pushing_states(m, 0.75, 0.4, g)
    # |p_o - p_r| exactly eps_p, and for half of them one float32 step beyond
    edge[:, 3:5], edge[:, 0:2] = torch.tensor([2.0, 1.0]), torch.tensor([1.25, 1.0])
    edge[: m // 2, 0] = torch.nextafter(edge[: m // 2, 0], torch.tensor(-math.inf))
    edge[:, 6:8] = torch.tensor([0.3, 0.0])
    far = [pushing_states(m, dist, 0.4, g) for dist in (1.0, 3.0)]
    s = torch.cat([*near, edge, *far])
    s[:, 2] += 0.5 * torch.randn(n, generator=g)
    s[:, 5] = math.pi * (2 * torch.rand(n, generator=g) - 1)
    s[:, 6:9] += 0.2 * torch.randn(n, 3, generator=g)
    s[:, 9:12] = 0.1 * torch.randn(n, 3, generator=g)
    return s


def trained_like(kind: str, state: torch.Tensor) -> DynamicsModel:
    """The paper profile's model ([64, 64], ReLU) with non-zero weights and input statistics."""
    model = DynamicsModel(kind, 0.2, 0.75, hidden_dims=[64, 64], activation="relu")
    if model.mlp is not None:
        g = torch.Generator().manual_seed(9)
        with torch.no_grad():
            for p in model.mlp.parameters():
                p.copy_(0.2 * torch.randn(p.shape, generator=g))
        model.update_normalization(state, state[:, 6:9])
    return model


@pytest.mark.parametrize("kind", ["residual", "kinematic", "learned"])
def test_estimator_is_bit_identical_to_the_whole_batch_reference(kind):
    """Chunks, in-place ops, one thread and (for the pure prior) skipped far rows change no bit: the
    estimate equals the reference computed at once on all rows with torch's threads as they are."""
    g = torch.Generator().manual_seed(10)
    s = mixed_states(402, g)  # not a multiple of the chunk sizes
    model = trained_like(kind, s)
    est = CAIEstimator(model, K=64, deviation=DEV, sigma=0.5, seed=3)
    actions = sample_achievable(s[:, 6:9], 64, DEV, torch.Generator().manual_seed(3))
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        ref = reference_cai(model, s, actions, 0.5)
        r = est(s)
        assert torch.get_num_threads() == 2  # restored after the single-threaded estimate
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(r, ref)
    contact = torch.linalg.vector_norm(s[:, 3:5] - s[:, 0:2], dim=-1) <= 0.75
    assert (r[contact] > 0).all()
    if kind == "kinematic":  # the skipped rows: exactly 0, with the boundary ulp on the right side
        assert (r[~contact] == 0).all() and (~contact[201:268]).sum() == 33
    else:
        assert (r[~contact] > 0).all()


def test_threads_share_the_chunks_under_inference_mode_with_the_same_numbers():
    """The trainer estimates inside torch.inference_mode, which (like no_grad) is per thread: the
    estimator's threads must run in it too, and give the one-thread numbers bit for bit."""
    g = torch.Generator().manual_seed(11)
    s = mixed_states(696, g)  # 11 model chunks: unequal parts for 2 and 3 threads
    model = trained_like("residual", s)
    threads = torch.get_num_threads()
    try:
        results = {}
        for n in (1, 2, 3):
            torch.set_num_threads(n)
            est = CAIEstimator(model, K=64, deviation=DEV, sigma=0.5, seed=3)
            with torch.inference_mode():
                results[n] = est(s)
            assert torch.get_num_threads() == n
            assert (est._pool is not None) == (n > 1)  # the threads did share the chunks
    finally:
        torch.set_num_threads(threads)
    assert results[1].is_inference() and (results[1] > 0).any()
    assert torch.equal(results[2], results[1]) and torch.equal(results[3], results[1])


def test_closed_form_is_bit_identical_to_the_reference_in_any_chunk_size():
    """Chunks and the skipped second pass where L = 0 provably (spreads well below sigma) change no
    bit; rows whose L > 0 (spreads of the order of sigma) are computed in full."""
    g = torch.Generator().manual_seed(11)
    spread = torch.logspace(-4, 0.5, 40)[:, None, None]  # in units of sigma = 0.5
    means = 0.5 * spread * torch.randn(40, 64, 2, generator=g)
    means[:4] = 0.0  # identical means
    ref, lower = reference_closed_form(means, 0.5)
    assert (lower[:30] == 0).all() and (lower[-5:] > 0).any()  # both kinds of rows
    assert torch.equal(ref[:4], torch.zeros(4)) and (ref[4:] > 0).all()
    for rows in (None, 1, 7, 40):
        assert torch.equal(cai_closed_form(means, 0.5, rows=rows), ref)
    # with gradients (no scratch buffers there): the same values, and a gradient
    means.requires_grad_()
    r = cai_closed_form(means, 0.5)
    r.sum().backward()
    assert torch.equal(r.detach(), ref) and means.grad[4:].abs().sum() > 0
