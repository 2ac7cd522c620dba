"""MuJoCo backend: scene (TaskSpec -> MJCF), low levels, the batched PushEnv, evaluation, rendering, bench.

torch's OpenMP threads busy-wait after each parallel region and starve `mujoco.batch`'s threads
(measured: 120 -> 170 batch steps/s at N = 64 with PASSIVE). The setting only takes effect if it is
in the environment before torch (libgomp) is loaded, so import caiman.sim before torch where it matters.
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# mujoco picks its GL backend at import: offscreen EGL unless the user chose one
os.environ.setdefault("MUJOCO_GL", "egl")

from caiman.sim.env import PushEnv  # noqa: E402
from caiman.sim.evaluate import EvalResult, evaluate  # noqa: E402
from caiman.sim.lowlevel import Advance, LowLevel, PlanarLowLevel  # noqa: E402
from caiman.sim.scene import build_mjcf, build_model  # noqa: E402

__all__ = [
    "Advance",
    "EvalResult",
    "LowLevel",
    "PlanarLowLevel",
    "PushEnv",
    "build_mjcf",
    "build_model",
    "evaluate",
]
