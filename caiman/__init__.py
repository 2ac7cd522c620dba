"""caiman: causal action influence for whole-body object pushing, on MuJoCo."""

__version__ = "0.1.0"
