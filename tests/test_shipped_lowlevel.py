"""The Go2 LL policy committed in reports/lowlevel-go2/: it meets the tracking targets, and the HL
env walks the Go2 with it well enough for the scripted pusher to push boxes to their targets."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from caiman.catalog import Catalog
from caiman.lowlevel.evaluate import evaluate_lowlevel
from caiman.lowlevel.report import TARGETS
from caiman.orchestrate.lowlevel_policy import POLICY_ENV, lowlevel_policy_for, spec_beside
from caiman.sim.evaluate import evaluate
from caiman.sim.scripted import ScriptedPusher

SHIPPED = Path(__file__).parents[1] / "reports" / "lowlevel-go2" / "policy.pt"

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_the_shipped_policy_tracks_commands_without_falling() -> None:
    assert SHIPPED.is_file(), f"{SHIPPED}: run `caiman lowlevel report --robot go2` after training"
    spec = spec_beside(SHIPPED)
    ev = evaluate_lowlevel(SHIPPED, spec, episodes=32, seconds=6.0, seed=7, nthread=1)
    for axis in ("vx", "vy", "wz"):
        assert ev.rms[axis] <= TARGETS[axis], (axis, ev.rms)
        assert ev.rms[axis] < 0.5 * ev.command_rms[axis]  # far better than standing still
    assert ev.fall_rate * ev.episodes <= 1  # at most one of 32 episodes; the target is 1% over 20 s


def test_the_shipped_report_is_the_default_profiles_and_guarded() -> None:
    """The committed report is of a default-profile policy, and a report of another profile's policy
    may not replace it (caiman.lowlevel.report.replace_refusal) without --force."""
    from caiman.lowlevel.report import default_report_folder, replace_refusal

    folder = SHIPPED.parent
    assert spec_beside(SHIPPED).profile == "default"
    assert (folder / "README.md").read_text().startswith("# lowlevel-go2 version ")
    assert folder.relative_to(folder.parents[1]) == default_report_folder("go2")
    reason = replace_refusal(folder, "go2", "smoke", SHIPPED)
    assert reason is not None and "default-profile" in reason, reason


def test_the_scripted_pusher_pushes_with_the_go2(monkeypatch) -> None:
    monkeypatch.setenv(POLICY_ENV, str(SHIPPED))
    task = Catalog().task("single_object").model_copy(update={"robot": "go2"})
    ll = lowlevel_policy_for(task)
    pushed = evaluate(
        task, ScriptedPusher(task), episodes=16, num_envs=16, seed=0, nthread=1, lowlevel_policy=ll
    )

    def still(obs):
        return torch.zeros(obs["policy"].shape[0], 3)

    idle = evaluate(task, still, episodes=16, num_envs=16, seed=0, nthread=1, lowlevel_policy=ll)
    assert idle.success_rate == 0.0 and pushed.unstable_episodes == 0
    assert pushed.success_rate >= 0.25, pushed.success_rate
    assert pushed.final_distances.mean() < 0.5 * idle.final_distances.mean()
