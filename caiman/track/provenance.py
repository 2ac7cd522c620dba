"""What produced a run: git commit and dirty flag, package versions, host."""

from __future__ import annotations

import functools
import json
import platform
import socket
import subprocess
from importlib import metadata
from pathlib import Path

PACKAGES = ("caiman", "torch", "mujoco", "rsl-rl-lib", "mlflow", "optuna", "pydantic", "numpy")


@functools.cache
def git_info() -> dict[str, str]:
    """Commit and dirty flag of the checkout caiman runs from (explicit: MLflow would look at sys.argv[0])."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        return {"commit": commit, "dirty": str(bool(status)).lower()}
    except (OSError, subprocess.SubprocessError):
        return {"commit": "unknown", "dirty": "unknown"}


@functools.cache
def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def host() -> str:
    return socket.gethostname()


def provenance_tags() -> dict[str, str]:
    """The tags every caiman run carries: git commit and dirty flag, package versions, host."""
    git = git_info()
    return {
        "caiman.git_commit": git["commit"],
        "caiman.git_dirty": git["dirty"],
        "mlflow.source.git.commit": git["commit"],
        "caiman.versions": json.dumps(package_versions(), sort_keys=True),
        "caiman.host": host(),
    }
