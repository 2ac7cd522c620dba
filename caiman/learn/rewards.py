"""The HL reward: named terms, weighted from the MethodSpec (Table II).

r = dt * (w1 r_task + w2 r_CAI + w3 r_reg)   (CAI methods)
r = dt * (w1 r_task + w4 r_RND + w3 r_reg)   (RND methods; rsl-rl's RND adds its term, scaled by dt too)
r = dt * (w1 r_task + w5 r_heu + w3 r_reg)   (Heuristics)

The factor dt (the HL step) follows Isaac Lab's reward manager, which multiplies every weighted term
by the step, and rsl-rl's RND, which scales its weight by the step: the paper's coefficients keep
their relative sizes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from caiman.learn.influence import adaptive_weight
from caiman.sim.layout import STATE
from caiman.spec import MethodSpec


@dataclass
class StepContext:
    """What the reward terms see of one HL step (all tensors (N, ...), before any reset)."""

    success: torch.Tensor  # (N,) bool: object within eps_s of the target
    action: torch.Tensor  # (N, 3) the clipped command of this step
    prev_action: torch.Tensor  # (N, 3) the clipped command of the previous step (0 after a reset)
    next_state: torch.Tensor  # (N, 12) s_h at the end of the step
    cai: torch.Tensor | None = None  # (N,) raw r_CAI of next_state


def task_success(ctx: StepContext) -> torch.Tensor:
    """Sparse task reward 1[|p_o - p_t| < eps_s]."""
    return ctx.success.float()


def action_rate(ctx: StepContext) -> torch.Tensor:
    """Action-rate regulariser |a_h - a_h,prev|^2 (weighted by a negative w3)."""
    return (ctx.action - ctx.prev_action).square().sum(-1)


def heuristic(ctx: StepContext) -> torch.Tensor:
    """Distance heuristic exp(-|p_r - p_o|)."""
    return torch.exp(
        -torch.linalg.norm(ctx.next_state[:, STATE.robot_xy] - ctx.next_state[:, STATE.object_xy], dim=-1)
    )


def causal_influence(ctx: StepContext) -> torch.Tensor:
    """Raw CAI of the reached state (computed by the CAI estimator)."""
    assert ctx.cai is not None, "the CAI term needs StepContext.cai"
    return ctx.cai


Term = Callable[[StepContext], torch.Tensor]


class RewardComposer:
    """Weights the method's named terms and sums them; returns the total and each weighted term."""

    def __init__(self, method: MethodSpec, dt: float):
        assert method.w1 is not None
        self.method = method
        self.dt = dt
        self.terms: dict[str, tuple[Term, float]] = {
            "task": (task_success, method.w1),
            "action_rate": (action_rate, method.w3),
        }
        if method.bonus == "heuristic":
            self.terms["heuristic"] = (heuristic, method.w5)

    @property
    def needs_cai(self) -> bool:
        return self.method.bonus == "cai"

    def __call__(self, ctx: StepContext) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        weighted = {name: weight * fn(ctx) for name, (fn, weight) in self.terms.items()}
        if self.needs_cai:
            r = causal_influence(ctx)
            m = self.method
            weighted["cai"] = adaptive_weight(r, m.w2b, m.alpha1, m.alpha2) * r
        total = self.dt * torch.stack(list(weighted.values())).sum(0)
        return total, {name: self.dt * value for name, value in weighted.items()}
