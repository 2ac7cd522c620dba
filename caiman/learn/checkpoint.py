"""Checkpoint files: atomic writes (a crash or a full disk keeps the previous file) and a restricted
load (a tampered file cannot run code). Kept apart from the training loop so a process that only
writes or reads checkpoints does not import rsl-rl."""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):  # make a rename itself durable
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """`write(tmp)` to a temporary file in the same folder, fsync, then rename: a crash keeps the old
    file, and a full disk is not left full of our half-written one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    for stale in path.parent.glob(f".{path.name}.tmp*"):  # left by a writer that was killed mid-write
        with contextlib.suppress(OSError):
            stale.unlink()
    _fsync_folder(path.parent)
    return path


def atomic_torch_save(obj: Any, path: Path) -> None:
    """torch.save through atomic_write. It serialises to memory first and writes the bytes with
    Python's file I/O: torch's own zip writer reports a full disk as "unexpected pos 64 vs 0", not as
    ENOSPC, so a write error would not say what happened."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write(path, lambda tmp: tmp.write_bytes(buffer.getbuffer()))


def _checkpoint_globals() -> list:
    """What a checkpoint may contain beyond tensors and builtins: numpy arrays and tensordicts."""
    import numpy as np
    from tensordict import TensorDict
    from tensordict._reductions import _make_td

    dtypes = {type(np.dtype(c)) for c in "?bhilqBHILQefdgFDG"}
    return [np._core.multiarray._reconstruct, np.ndarray, np.dtype, *dtypes, TensorDict, _make_td]


def load_checkpoint(path: Path) -> dict:
    """torch.load restricted to the types a checkpoint holds: a tampered file cannot run code."""
    with torch.serialization.safe_globals(_checkpoint_globals()):
        return torch.load(path, weights_only=True)
