"""caiman: causal action influence for whole-body object pushing, on MuJoCo."""

import os as _os

# torch's OpenMP threads busy-wait by default and starve mujoco.batch's threads (measured while
# planning: PASSIVE raised the env from 120 to 170 batch steps/s at 64 envs); set before anything
# imports torch.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
