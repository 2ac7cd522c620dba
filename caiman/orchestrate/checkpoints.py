"""A run's checkpoint before it resumes: the local one if it loads, else the copy uploaded to its MLflow
run (another machine, a wiped work folder, a damaged file), else none. For HL runs (execute) and LL
runs (`caiman lowlevel train`) alike: `run` is anything with `run_id` and `client` (RunWriter)."""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

CHECKPOINT = "checkpoint.pt"


def fetch_checkpoint(tracker, workdir: Path) -> bool:
    """Put the checkpoint uploaded to the run into `workdir` (when it has none); whether one is there."""
    target = workdir / CHECKPOINT
    if target.exists():
        return True
    try:
        import mlflow

        local = mlflow.artifacts.download_artifacts(
            run_id=tracker.run_id,
            artifact_path=f"checkpoints/{CHECKPOINT}",
            dst_path=str(workdir / "download"),
            tracking_uri=tracker.client.tracking_uri,
        )
    except Exception:
        return False  # none uploaded yet: start from scratch (metrics are deduplicated by step)
    shutil.move(local, target)
    return True


def _damaged(path: Path) -> str | None:
    """Why the checkpoint at `path` cannot be loaded (None: it loads)."""
    import pickle
    import zipfile

    from caiman.learn.checkpoint import load_checkpoint

    if path.stat().st_size == 0:
        return "empty file"
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; its directory comes last
        return "truncated, or not a checkpoint file"
    try:
        state = load_checkpoint(path)
    except pickle.UnpicklingError:  # the safe loader met a type no checkpoint holds: never run it
        return "it holds objects other than tensors and arrays; the safe loader refused it"
    except EOFError:
        return "truncated"
    except Exception as exc:  # truncated zip, garbage bytes, ...
        text = str(exc).strip().splitlines()
        return f"unreadable: {type(exc).__name__}: {text[0][:120]}" if text else type(exc).__name__
    if not isinstance(state, dict) or "iteration" not in state:
        return "not a caiman checkpoint"
    return None


def intact_checkpoint(tracker, workdir: Path) -> None:
    """Leave in `workdir` only a checkpoint that loads, or none. A damaged local file (empty,
    truncated, garbage) is set aside as `checkpoint.pt.damaged` and replaced by the copy uploaded to
    the MLflow run; if that is missing or damaged too, the run starts over (the metrics it logged
    stay, and the replayed steps are not logged twice)."""
    path = workdir / CHECKPOINT
    if not path.exists() and not fetch_checkpoint(tracker, workdir):
        return
    why = _damaged(path)
    if why is None:
        return
    _set_aside(path, why)
    if fetch_checkpoint(tracker, workdir):
        why = _damaged(path)
        if why is None:
            print(f"resuming from the checkpoint uploaded to MLflow run {tracker.run_id}", file=sys.stderr)
            return
        _set_aside(path, why, ".uploaded")
    print(f"warning: run {tracker.run_id} has no intact checkpoint: training starts over", file=sys.stderr)


def _set_aside(path: Path, why: str, suffix: str = "") -> None:
    aside = path.with_name(f"{CHECKPOINT}.damaged{suffix}")
    os.replace(path, aside)
    print(f"warning: damaged checkpoint {path} ({why}); kept as {aside.name}", file=sys.stderr)
