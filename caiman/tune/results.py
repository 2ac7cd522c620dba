"""What a study reports: the result of `tune()`, and one line per trial as it finishes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from caiman.tune.storage import _storage


@dataclass
class TuneResult:
    study: str
    storage: str
    best_value: float | None
    best_params: dict[str, Any]
    overlay: Path | None
    complete: int
    pruned: int
    failed: int
    best_trial: int | None = None
    trials: list[dict[str, Any]] = field(default_factory=list)


def trial_line(trial: Any) -> str:
    """One finished trial in words: number, state, objective value (or the last reported one of a
    pruned trial, and its iteration), and its params."""
    value = trial.value
    where = ""
    if value is None and trial.intermediate_values:
        step = max(trial.intermediate_values)
        value, where = trial.intermediate_values[step], f" at iteration {step}"
    shown = "-" if value is None else f"{value:.4f}"
    params = "  ".join(f"{k}={_short(v)}" for k, v in sorted(trial.params.items()))
    return f"trial {trial.number} {trial.state.name.lower()}: value {shown}{where}  {params}".rstrip()


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


class TrialLines:
    """Echo one line per trial that finished (complete, pruned, failed) since the last look; the
    trials already finished when it was made are not repeated."""

    def __init__(self, study_name: str, storage: str, echo: Callable[[str], None] | None) -> None:
        self.study_name, self.storage, self.echo = study_name, storage, echo
        self.seen: set[int] = set() if echo is None else {t.number for t in self._finished()}

    def _finished(self) -> list[Any]:
        import optuna

        study = optuna.load_study(study_name=self.study_name, storage=_storage(self.storage))
        return [t for t in study.get_trials(deepcopy=False) if t.state.is_finished()]

    def poll(self) -> None:
        if self.echo is None:
            return
        for trial in sorted(self._finished(), key=lambda t: t.number):
            if trial.number not in self.seen:
                self.seen.add(trial.number)
                self.echo(trial_line(trial))
