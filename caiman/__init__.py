"""caiman: causal action influence for whole-body object pushing, on MuJoCo."""

import os as _os

# torch's OpenMP threads busy-wait by default and starve mujoco.batch's threads (measured while
# planning: PASSIVE raised the env from 120 to 170 batch steps/s at 64 envs). The setting only takes
# effect if it is in the environment before torch (libgomp) is loaded; every caiman.* import runs
# this first.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# mujoco picks its GL backend at import: offscreen EGL unless the user chose one
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
