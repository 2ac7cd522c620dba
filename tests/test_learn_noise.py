"""Colored noise statistics and the colored Gaussian distribution inside rsl-rl's PPO."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict
from torch.distributions import Normal

from caiman.learn.noise import ColoredGaussianDistribution, ColoredNoise, autocorrelation, spectral_gains

T = 100


def pooled_lag1(y: torch.Tensor, demean: bool) -> float:
    """Lag-1 autocorrelation pooled over all sequences (last dim is time)."""
    if demean:
        y = y - y.mean(-1, keepdim=True)
    return float((y[..., :-1] * y[..., 1:]).mean() / y.square().mean())


def test_expected_lag1_autocorrelation_of_the_generator():
    # Exact for this generator: rho(1) = sum_k G_k^2 cos(2 pi k / T) / sum_k G_k^2 over all T bins,
    # G_k^2 = f_k^-beta with f_0 := 1/T. For T = 100: 0 (beta 0), 0.328 (beta 0.5), 0.670 (beta 1);
    # the continuous-spectrum limit T -> inf is C(sqrt 2) / sqrt 2 = 0.374 for beta = 0.5.
    assert autocorrelation(T, 0.0, 1) == pytest.approx(0.0, abs=1e-12)
    assert autocorrelation(T, 0.5, 1) == pytest.approx(0.3284, abs=1e-3)
    assert autocorrelation(T, 1.0, 1) == pytest.approx(0.6697, abs=1e-3)


@pytest.mark.parametrize("beta", [0.0, 0.5, 1.0])
def test_noise_has_unit_variance_and_the_expected_correlation(beta):
    noise = ColoredNoise(num_envs=4000, num_actions=3, length=T, beta=beta, seed=0)
    y = noise.sequences.double()
    assert y.shape == (4000, 3, T)
    assert y.mean().item() == pytest.approx(0.0, abs=0.02)
    assert y.var(dim=(0, 1))[[0, T // 2, T - 1]].tolist() == pytest.approx([1.0] * 3, abs=0.06)
    assert y.square().mean().item() == pytest.approx(1.0, abs=0.02)
    assert pooled_lag1(y, demean=False) == pytest.approx(autocorrelation(T, beta, 1), abs=0.015)
    # Removing each sequence's own mean also removes its DC bin: that estimator expects
    # (T-1)/T * rho_noDC(1), 0.299 for beta = 0.5 -- the "about 0.3" usually quoted.
    power = spectral_gains(T, beta).double().square()
    k = torch.arange(power.shape[0], dtype=torch.float64)
    weight = torch.full_like(power, 2.0)
    weight[0], weight[-1] = 0.0, 1.0
    rho_no_dc = float((weight * power * torch.cos(2 * torch.pi * k / T)).sum() / (weight * power).sum())
    assert pooled_lag1(y, demean=True) == pytest.approx((T - 1) / T * rho_no_dc, abs=0.015)
    if beta == 0.5:
        assert (T - 1) / T * rho_no_dc == pytest.approx(0.30, abs=0.01)


def test_sample_walks_the_sequence_and_reset_regenerates():
    noise = ColoredNoise(num_envs=4, num_actions=2, length=5, beta=0.5, seed=1)
    seq = noise.sequences.clone()
    for t in range(3):
        assert torch.equal(noise.sample(), seq[:, :, t])
    noise.reset(torch.tensor([1, 3]))
    out = noise.sample()
    assert torch.equal(out[[0, 2]], seq[[0, 2], :, 3])
    assert torch.equal(out[[1, 3]], noise.sequences[[1, 3], :, 0])
    assert not torch.equal(noise.sequences[[1, 3]], seq[[1, 3]])
    for _ in range(2):
        noise.sample()  # envs 0, 2 now past the end: they get a new sequence instead of failing
    assert torch.equal(noise.index, torch.tensor([1, 3, 1, 3]))


def test_noise_state_dict_round_trip():
    a = ColoredNoise(num_envs=8, num_actions=3, length=10, beta=0.5, seed=2)
    for _ in range(4):
        a.sample()
    a.reset(torch.tensor([2]))
    b = ColoredNoise(num_envs=8, num_actions=3, length=10, beta=0.5, seed=99)
    b.load_state_dict(a.state_dict())
    for step in range(25):
        assert torch.equal(a.sample(), b.sample())
        if step % 7 == 0:
            a.reset(torch.tensor([step % 8]))
            b.reset(torch.tensor([step % 8]))


@pytest.mark.parametrize("std_type", ["scalar", "log"])
def test_log_prob_and_entropy_match_a_torch_normal(std_type):
    dist = ColoredGaussianDistribution(3, init_std=0.7, std_type=std_type, num_envs=5)
    mean = torch.randn(5, 3)
    dist.update(mean)
    x = torch.randn(5, 3)
    ref = Normal(mean, torch.full((3,), 0.7))
    assert torch.allclose(dist.log_prob(x), ref.log_prob(x).sum(-1))
    assert torch.allclose(dist.entropy, ref.entropy().sum(-1))


def test_colored_sample_needs_configuration_and_matching_envs():
    dist = ColoredGaussianDistribution(3)
    dist.update(torch.zeros(4, 3))
    with torch.inference_mode(), pytest.raises(RuntimeError, match="configure"):
        dist.sample()
    dist.noise.configure(num_envs=5, num_actions=3, length=T, beta=0.5, seed=0)
    with torch.inference_mode(), pytest.raises(ValueError, match="holds"):
        dist.sample()


def test_ppo_rollout_uses_colored_noise_and_update_leaves_it_alone():
    num_envs, steps, seed = 6, 8, 3
    obs = TensorDict({"policy": torch.randn(num_envs, 5)}, batch_size=[num_envs])
    groups = {"actor": ["policy"], "critic": ["policy"]}
    dist_cfg = {
        "class_name": "caiman.learn.noise:ColoredGaussianDistribution",
        "init_std": 0.5,
        "std_type": "scalar",
        "num_envs": num_envs,
        "length": T,
        "beta": 0.5,
        "seed": seed,
    }
    actor = MLPModel(obs, groups, "actor", 3, hidden_dims=[16], distribution_cfg=dist_cfg)
    critic = MLPModel(obs, groups, "critic", 1, hidden_dims=[16])
    storage = RolloutStorage("rl", num_envs, steps, obs, [3], "cpu")
    alg = PPO(actor, critic, storage, num_learning_epochs=2, num_mini_batches=2)
    dist = alg.get_policy().distribution
    assert isinstance(dist, ColoredGaussianDistribution)
    twin = ColoredNoise(num_envs, 3, T, 0.5, seed)

    g = torch.Generator().manual_seed(0)
    alg.train_mode()
    with torch.inference_mode():
        for step in range(steps):
            actions = alg.act(obs)
            expected = alg.get_policy()(obs) + 0.5 * twin.sample()
            assert torch.allclose(actions, expected, atol=1e-6)
            obs = TensorDict({"policy": torch.randn(num_envs, 5, generator=g)}, batch_size=[num_envs])
            dones = torch.zeros(num_envs, dtype=torch.long)
            if step == 3:
                dones[[0, 4]] = 1
            alg.process_env_step(obs, torch.randn(num_envs, generator=g), dones, {})
            done_ids = dones.nonzero().flatten()
            dist.noise.reset(done_ids)
            twin.reset(done_ids)
        alg.compute_returns(obs)
    before = dist.noise.state_dict()
    alg.update()
    after = dist.noise.state_dict()
    assert torch.equal(before["index"], after["index"])
    assert torch.equal(before["sequences"], after["sequences"])
    assert torch.equal(after["index"], torch.tensor([4, 8, 8, 8, 4, 8]))
