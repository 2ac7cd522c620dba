"""Reward terms: hand-computed values, Table II weights, the adaptive CAI weight, the dt factor."""

from __future__ import annotations

import math

import torch

from caiman.catalog import Catalog
from caiman.learn.influence import adaptive_weight
from caiman.learn.rewards import RewardComposer, StepContext


def _ctx(cai=None) -> StepContext:
    state = torch.zeros(2, 12)
    state[0, 0:2] = torch.tensor([0.0, 0.0])
    state[0, 3:5] = torch.tensor([3.0, 4.0])  # 5 m apart
    state[1, 3:5] = torch.tensor([0.6, 0.8])  # 1 m apart
    return StepContext(
        success=torch.tensor([True, False]),
        action=torch.tensor([[1.0, 0.0, 0.0], [0.5, 0.5, 0.5]]),
        prev_action=torch.tensor([[0.0, 0.0, 0.0], [0.5, 0.5, -0.5]]),
        next_state=state,
        cai=cai,
    )


def _method(catalog: Catalog, name: str, task: str = "single_object"):
    m = catalog.method(name)
    return m.model_copy(update={"w1": catalog.task(task).w1})


def test_heuristics_terms_by_hand(catalog: Catalog) -> None:
    total, terms = RewardComposer(_method(catalog, "heuristics"), dt=0.2)(_ctx())
    assert set(terms) == {"task", "action_rate", "heuristic"}
    torch.testing.assert_close(terms["task"], torch.tensor([0.2 * 15.0, 0.0]))
    torch.testing.assert_close(terms["action_rate"], torch.tensor([0.2 * -5e-3 * 1.0, 0.2 * -5e-3 * 1.0]))
    torch.testing.assert_close(
        terms["heuristic"], torch.tensor([0.2 * 0.01 * math.exp(-5.0), 0.2 * 0.01 * math.exp(-1.0)])
    )
    torch.testing.assert_close(total, terms["task"] + terms["action_rate"] + terms["heuristic"])


def test_cai_term_uses_the_adaptive_weight(catalog: Catalog) -> None:
    m = _method(catalog, "caiman", "single_wall")
    r = torch.tensor([1e-4, 3e-4])  # below and above alpha1 = 1.2e-4
    total, terms = RewardComposer(m, dt=0.2)(_ctx(cai=r))
    assert set(terms) == {"task", "action_rate", "cai"}
    w2 = torch.tensor([40.0, 40.0 + (3e-4 - 12e-5) / 1.5e-6])
    torch.testing.assert_close(adaptive_weight(r, 40.0, 12e-5, 1.5e-6), w2)
    torch.testing.assert_close(terms["cai"], 0.2 * w2 * r)
    torch.testing.assert_close(terms["task"], torch.tensor([0.2 * 40.0, 0.0]))


def test_rnd_and_none_have_only_task_and_regulariser(catalog: Catalog) -> None:
    _, terms = RewardComposer(_method(catalog, "rnd_object"), dt=0.2)(_ctx())
    assert set(terms) == {"task", "action_rate"}  # rsl-rl's RND adds its own term inside PPO
