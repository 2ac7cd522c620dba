"""Fault injection for the reliability tests; inert unless CAIMAN_FAULT is set.

    CAIMAN_FAULT=raise@5           an exception inside training, at the start of iteration 5
    CAIMAN_FAULT=nan@5:4           a physics blow-up: NaN velocities in the first 4 envs at iteration 5
    CAIMAN_FAULT=exit@5            the worker process dies at once (os._exit, no cleanup, like a crash)
    CAIMAN_FAULT=hang@5            the run stops at iteration 5 and sleeps until killed (a stuck
                                   worker, or one the test kills with its session)
    CAIMAN_FAULT=raise@5/3f2a      only in runs whose spec hash starts with 3f2a
    CAIMAN_FAULT_ONCE=DIR          each fault fires once per run (a marker file in DIR), so a retry or a
                                   rerun of the sweep then succeeds

Several faults are separated by commas.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

_PATTERN = re.compile(r"^(raise|nan|exit|hang)@(\d+)(?::(\d+))?(?:/([0-9a-f]+))?$")


class InjectedFault(RuntimeError):
    """Raised by a `raise@N` fault."""


@dataclass(frozen=True)
class Fault:
    kind: str
    iteration: int
    envs: int
    hash_prefix: str


def parse(text: str) -> list[Fault]:
    """The faults of a CAIMAN_FAULT value; a malformed entry is a ValueError naming it."""
    faults = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        match = _PATTERN.match(item)
        if match is None:
            raise ValueError(
                f"CAIMAN_FAULT entry {item!r}: expected KIND@ITERATION[:ENVS][/HASH], KIND one of raise, nan, exit, hang"
            )
        kind, it, envs, prefix = match.groups()
        faults.append(Fault(kind, int(it), int(envs or 1), prefix or ""))
    return faults


def inject(run: Any, iteration: int, env: Any) -> None:
    """Fire the faults due at `iteration` of `run` (a RunSpec or a LowLevelSpec: anything with a
    `hash`; called by the HL and the LL trainers each iteration)."""
    text = os.environ.get("CAIMAN_FAULT")
    if not text:
        return
    spec_hash = run.hash
    for fault in parse(text):
        if fault.iteration != iteration or not spec_hash.startswith(fault.hash_prefix):
            continue
        if not _first_time(fault, spec_hash):
            continue
        if fault.kind == "raise":
            raise InjectedFault(f"injected fault at iteration {iteration}")
        if fault.kind == "exit":
            os._exit(70)
        if fault.kind == "hang":
            while True:
                time.sleep(3600)
        env.unwrapped._qvel[: fault.envs] = np.nan


def _first_time(fault: Fault, spec_hash: str) -> bool:
    folder = os.environ.get("CAIMAN_FAULT_ONCE")
    if not folder:
        return True
    marker = Path(folder) / f"{spec_hash}-{fault.kind}-{fault.iteration}"
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch(exist_ok=False)
    except FileExistsError:
        return False
    return True
