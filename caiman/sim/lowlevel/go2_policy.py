"""A loaded Go2 low-level policy, the one thing the simulator needs to walk the Go2.

Where the policy comes from (CAIMAN_LOWLEVEL_POLICY, the MLflow registry, a run's pinned copy) is
decided above the simulator, in caiman.orchestrate.lowlevel_policy; the simulator only receives a
`Go2Policy` and runs it. `load_policy` is the one place a TorchScript file becomes a policy module,
with the (N, 48) -> (N, 12) check.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import torch

from caiman.errors import SpecError
from caiman.sim.go2_velocity_terms import POLICY_DIM
from caiman.spec.lowlevel import LowLevelSpec

TRAIN_HINT = "`caiman lowlevel train --robot go2` trains and registers one"


class Go2Policy(NamedTuple):
    """A TorchScript LL policy, the LowLevelSpec it was trained with, and where it came from.

    A tuple, so `module, spec, source = policy` works where the three used to travel apart."""

    module: torch.jit.ScriptModule
    spec: LowLevelSpec
    source: str


def load_policy(file: Path, source: str) -> torch.jit.ScriptModule:
    """The TorchScript policy in `file`, checked to map (N, 48) observations to (N, 12) actions;
    anything else is one SpecError line (labelled `source`) that names the command that trains one."""
    try:
        policy = torch.jit.load(str(file), map_location="cpu")
        with torch.inference_mode():
            out = policy(torch.zeros(2, POLICY_DIM))
    except Exception as err:
        msg = f"{file}: not a TorchScript low-level policy ({type(err).__name__}); {TRAIN_HINT}"
        raise SpecError(source, msg) from None
    if tuple(out.shape) != (2, 12):
        raise SpecError(
            source,
            f"{file}: maps (N, {POLICY_DIM}) observations to {tuple(out.shape[1:])}, not (N, 12)",
        )
    return policy
