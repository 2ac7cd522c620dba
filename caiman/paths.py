"""Where local run state lives: one rule for every kind of run, importable from any layer."""

from __future__ import annotations

import os
from pathlib import Path


def workdir_root() -> Path:
    """Local scratch for checkpoints: `CAIMAN_WORKDIR`, else `.caiman/runs` in the working folder."""
    return Path(os.environ.get("CAIMAN_WORKDIR", Path.cwd() / ".caiman" / "runs"))
