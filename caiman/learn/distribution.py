"""rsl-rl's Gaussian action distribution with an optionally bounded mean.

`BoundedGaussianDistribution(..., bound=L)` takes the actor MLP's output mu to the mean
L * tanh(mu / L): near mu = 0 it is the identity, and the mean can never leave the command limits,
so a policy cannot park its mean far past a limit where no exploration noise changes the clipped
command (the saturation measured on the committed runs). Samples are mean + std * noise as before,
with the Gaussian log-probability of the sample; the env still clips what it executes.
`bound=None` is rsl-rl's GaussianDistribution exactly. L is not a parameter: checkpoints keep their keys.

Wired by `distribution_cfg = {"class_name": "caiman.learn.distribution:BoundedGaussianDistribution",
"bound": [vx, vy, wz], ...}` (see caiman.learn.trainer.rsl_config).
"""

from __future__ import annotations

import torch
from rsl_rl.modules.distribution import GaussianDistribution
from torch import Tensor, nn


class TanhMean(nn.Module):
    """The export-friendly deterministic output: L * tanh(mu / L) (TorchScript-able)."""

    def __init__(self, bound: Tensor) -> None:
        super().__init__()
        self.register_buffer("bound", bound.clone())

    def forward(self, mlp_output: Tensor) -> Tensor:
        return self.bound * torch.tanh(mlp_output / self.bound)


class BoundedGaussianDistribution(GaussianDistribution):
    """GaussianDistribution whose mean is L * tanh(mu / L) when `bound` (L, one per action) is given."""

    def __init__(
        self,
        output_dim: int,
        init_std: float = 1.0,
        std_range: tuple[float, float] = (1e-6, 1e6),
        std_type: str = "scalar",
        learn_std: bool = True,
        bound: list[float] | None = None,
    ) -> None:
        super().__init__(output_dim, init_std, std_range, std_type, learn_std)
        if bound is not None and len(bound) != output_dim:
            raise ValueError(f"bound has {len(bound)} entries for {output_dim} actions")
        self._bound = None if bound is None else torch.tensor(bound, dtype=torch.float32)

    def bounded(self, mlp_output: Tensor) -> Tensor:
        if self._bound is None:
            return mlp_output
        bound = self._bound.to(mlp_output)
        return bound * torch.tanh(mlp_output / bound)

    def update(self, mlp_output: Tensor) -> None:
        super().update(self.bounded(mlp_output))

    def deterministic_output(self, mlp_output: Tensor) -> Tensor:
        return self.bounded(mlp_output)

    def as_deterministic_output_module(self) -> nn.Module:
        if self._bound is None:
            return super().as_deterministic_output_module()
        return TanhMean(self._bound)
