"""Causal action influence (CAI) of the HL command on the object's next position.

r_CAI(s) = (1/K) sum_i KL(N(mu_i, sigma^2 I) || (1/K) sum_k N(mu_k, sigma^2 I)), mu_k = f(s, a_k), with
a_k ~ U[v_r +- deviation] (the achievable velocities); the KL of a Gaussian to a mixture is the mean of
Durrieu et al.'s (2012) variational upper bound U and product lower bound L (clamped at 0). All
means equal gives 0; for a small spread of the means r_CAI ~ tr(Cov_k mu_k) / (2 sigma^2).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, wait

import torch
from torch import Tensor

from caiman.learn.dynamics import DynamicsModel, object_distance
from caiman.sim.layout import STATE

# Rows are independent, so CAI runs in chunks of states with the same numbers as the whole batch.
# The closed form's K x K temporaries (32 x 64 x 64 floats, 512 KiB) and the MLP's activations
# (64 x 64 x 64 floats) stay in the L2 cache and are reused by the allocator: the whole batch at once
# (1024 envs: 16 MiB temporaries) cost ~28k page faults and 2x the time per call, measured.
CHUNK_ROWS = 32
MODEL_CHUNK_ROWS = 64


def sample_achievable(
    velocity: Tensor, K: int, deviation: Sequence[float] | Tensor, generator: torch.Generator
) -> Tensor:
    """K velocities per row, uniform in velocity +- deviation: (N, 3) -> (N, K, 3)."""
    dev = torch.as_tensor(deviation, dtype=velocity.dtype, device=velocity.device)
    u = torch.rand(velocity.shape[0], K, velocity.shape[-1], generator=generator, device=generator.device)
    return velocity[:, None, :] + (2 * u.to(velocity) - 1) * dev


def pairwise_sq_dist(means: Tensor) -> Tensor:
    """D_ik = |mu_i - mu_k|^2: (N, K, d) -> (N, K, K).

    The |a|^2 + |b|^2 - 2ab expansion (one batched matmul) cancels in float32 when the spread is tiny
    relative to the means, so the means are centred per row first: then |a|^2 is of the order of the
    spread itself and the expansion keeps ~1e-6 relative precision (tested against float64).
    """
    x = means - means.mean(dim=1, keepdim=True)
    sq = x.square().sum(-1)
    dist = sq[:, :, None] + sq[:, None, :]
    return dist.baddbmm_(x, x.transpose(1, 2), alpha=-2.0).clamp_min_(0.0)


def _neg_log_mean_exp(dist: Tensor, scale: float, out: Tensor | None = None) -> Tensor:
    """-log((1/K) sum_k exp(-scale D_ik)), exact for tiny spreads; `out` (dist's shape) is scratch,
    for inputs that need no gradient.

    Since D_ii = 0, the mean lies in [1/K, 1]; log1p(mean(expm1(.))) keeps full relative precision where
    log K - logsumexp cancels to a few float32 ulps (CAI ~ 1e-4 at sigma = 1.6 m).
    """
    if out is None:
        return -torch.log1p(torch.expm1(dist * -scale).mean(dim=-1))
    return torch.mul(dist, -scale, out=out).expm1_().mean(dim=-1).log1p_().neg_()


def cai_bounds(means: Tensor, sigma: float, scratch: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Per-component upper and lower bounds (U_i, L_i) of KL(N_i || mixture): (N, K, d) -> 2 x (N, K).

    `scratch`, for inputs that need no gradient: at least N * K * K floats, reused for temporaries."""
    d = means.shape[-1]
    dist = pairwise_sq_dist(means)
    tmp = None if scratch is None else scratch[: dist.numel()].view(dist.shape)
    upper = _neg_log_mean_exp(dist, 1 / (2 * sigma**2), tmp)
    offset = 0.5 * d * (math.log(2) - 1)  # < 0: L_i = max(0, offset + n_i)
    # n_i = -log mean_k exp(-D_ik / 4 sigma^2) <= mean_k D_ik / 4 sigma^2 (Jensen). Where that bound
    # stays 3% below -offset for every row, L = 0 exactly (float32 rounding is ~1e-6 relative), so the
    # second expm1 pass is skipped: typical at sigma 0.5 m, where one HL step moves the box < 0.1 m.
    if tmp is not None and float(dist.mean(dim=-1).max()) / (4 * sigma**2) < -0.97 * offset:
        return upper, torch.zeros_like(upper)
    lower = (offset + _neg_log_mean_exp(dist, 1 / (4 * sigma**2), tmp)).clamp_min(0)
    return upper, lower


def cai_closed_form(means: Tensor, sigma: float, rows: int | None = None) -> Tensor:
    """r_CAI = mean_i (U_i + L_i) / 2 for K predicted means per row: (N, K, d) -> (N,).

    Rows are independent: without gradients, `rows` at a time (default CHUNK_ROWS) keep the K x K
    temporaries in cache, with the same numbers as the whole batch at once."""
    if torch.is_grad_enabled() and means.requires_grad:  # out= buffers do not differentiate
        upper, lower = cai_bounds(means, sigma)
        return 0.5 * (upper + lower).mean(dim=-1)
    rows = rows or CHUNK_ROWS
    n, k = means.shape[0], means.shape[1]
    out = means.new_empty(n)
    scratch = means.new_empty(min(rows, n) * k * k)
    for i in range(0, n, rows):
        upper, lower = cai_bounds(means[i : i + rows], sigma, scratch)
        torch.mean(upper.add_(lower), dim=-1, out=out[i : i + rows]).mul_(0.5)
    return out


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """torch on one thread inside: CAI is hundreds of small ops, each a parallel region on several
    threads; on the loaded 2-core machine two threads' barriers made the same ops 1.2-60x slower than
    one thread (measured at 128 and 1024 envs). The numbers do not depend on the thread count (tested)."""
    n = torch.get_num_threads()
    if n == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(n)


def adaptive_weight(r: Tensor, w2b: float, alpha1: float, alpha2: float) -> Tensor:
    """The paper's CAI weight w2 = w2b + max(0, r - alpha1) / alpha2."""
    return w2b + (r - alpha1).clamp(min=0) / alpha2


class CAIEstimator:
    """r_CAI(s_h) from a DynamicsModel: K achievable velocities around each state's robot velocity.

    Its own generator (seeded from the run seed) draws the velocities, so the bonus is reproducible and
    independent of torch's global RNG; save it with state_dict() for exact resume.
    """

    def __init__(
        self,
        model: DynamicsModel,
        K: int,
        deviation: Sequence[float],
        sigma: float,
        seed: int,
        device: str | torch.device = "cpu",
    ) -> None:
        self.model = model
        self.K = int(K)
        self.deviation = tuple(float(x) for x in deviation)
        self.sigma = float(sigma)
        self.generator = torch.Generator(device=torch.device(device))
        self.generator.manual_seed(int(seed))
        self._pool: ThreadPoolExecutor | None = None  # made at the first multi-threaded call
        self._pool_size = 0

    @property
    def dt(self) -> float:
        return self.model.dt

    @torch.no_grad()
    def __call__(self, state: Tensor) -> Tensor:
        """state (N, 12) -> r_CAI (N,); the model runs on MODEL_CHUNK_ROWS x K inputs at a time.

        Under the pure kinematic prior a state beyond eps_p from the object gets the same prediction
        (no motion) for every action, hence r_CAI = 0 exactly: only the others are evaluated.
        With torch set to T > 1 threads (a run with the machine to itself), T Python threads share
        the chunks, each chunk on one torch thread: the chunks and their ops are the same as on one
        thread, so the numbers are too (tested), and the work runs on T cores without the intra-op
        barriers that single_thread avoids.
        """
        actions = sample_achievable(state[:, STATE.robot_velocity], self.K, self.deviation, self.generator)
        threads = torch.get_num_threads() if state.device.type == "cpu" else 1
        with single_thread():
            return self._estimate(state, actions, threads)

    def _estimate(self, state: Tensor, actions: Tensor, threads: int) -> Tensor:
        if self.model.kind != "kinematic":
            return self._cai(state, actions, threads)
        out = state.new_zeros(state.shape[0])
        rows = (object_distance(state) <= self.model.eps_p).nonzero().flatten()
        if len(rows):
            out[rows] = self._cai(state[rows], actions[rows], threads)
        return out

    def _cai(self, state: Tensor, actions: Tensor, threads: int = 1) -> Tensor:
        out = state.new_empty(state.shape[0])
        starts = list(range(0, state.shape[0], MODEL_CHUNK_ROWS))

        # thread-local, so carried into the pool's threads
        inference, grad = torch.is_inference_mode_enabled(), torch.is_grad_enabled()

        def run(part: list[int]) -> None:
            with torch.inference_mode(inference), torch.set_grad_enabled(grad):
                chunks(part)

        def chunks(part: list[int]) -> None:
            for i in part:
                s = slice(i, i + MODEL_CHUNK_ROWS)
                # CAI is translation invariant: use displacements, finer than absolute positions in float32.
                means = self.model.displacement(state[s, None, :], actions[s])
                out[s] = cai_closed_form(means, self.sigma)

        threads = min(threads, len(starts))
        if threads <= 1:
            chunks(starts)
            return out
        if self._pool is None or self._pool_size < threads:
            if self._pool is not None:
                self._pool.shutdown()
            self._pool, self._pool_size = ThreadPoolExecutor(threads, thread_name_prefix="cai"), threads
        per = -(-len(starts) // threads)
        futures = [self._pool.submit(run, starts[j : j + per]) for j in range(0, len(starts), per)]
        wait(futures)  # every chunk has finished (or failed) before the thread count is restored
        for f in futures:
            f.result()
        return out

    def state_dict(self) -> dict:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, sd: dict) -> None:
        self.generator.set_state(sd["generator"])
