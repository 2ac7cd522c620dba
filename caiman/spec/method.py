"""MethodSpec: a method's reward terms, bonus (CAI or RND) and its settings (Table II)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field, model_validator

from caiman.spec.base import MAX_K, MAX_WIDTH, HiddenDims, PositiveFloat, PositiveInt, Strict

# --------------------------------------------------------------------------- method


class RNDSettings(Strict):
    """Random network distillation (rsl-rl's RND extension)."""

    learning_rate: PositiveFloat = Field(default=1e-3, description="predictor learning rate (-)")
    num_outputs: PositiveInt = Field(
        default=16, le=MAX_WIDTH, description=f"embedding size, at most {MAX_WIDTH} (-)"
    )
    predictor_hidden_dims: HiddenDims = Field(default_factory=lambda: [64, 64])
    target_hidden_dims: HiddenDims = Field(default_factory=lambda: [64, 64])
    state_normalization: bool = Field(default=True, description="running normalisation of the RND input")
    reward_normalization: bool = Field(default=False, description="running normalisation of the RND bonus")


class MethodSpec(Strict):
    """An exploration method and its reward coefficients (Table II)."""

    name: str = Field(description="method name (the YAML file's stem)")
    label: str = Field(default="", description="name in figures and legends")
    description: str = Field(default="", description="one line for listings")
    bonus: Literal["cai", "rnd", "heuristic", "none"] = Field(description="the intrinsic bonus")
    dynamics: Literal["kinematic", "learned", "residual"] | None = Field(
        default=None, description="CAI only: prior alone, MLP alone, or prior + residual MLP"
    )
    K: int = Field(
        default=64,
        ge=2,
        le=MAX_K,
        description=f"CAI: number of sampled achievable velocities, 2..{MAX_K} (-); CAI holds num_envs x K^2 "
        "distances, counted in the run's memory estimate",
    )
    action_deviation: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = Field(
        default=(0.3, 0.3, 0.4), description="CAI: half-widths around the current velocity (m/s, m/s, rad/s)"
    )
    sigma: PositiveFloat = Field(default=0.5, description="CAI: std of the object transition Gaussian (m)")
    eps_p: PositiveFloat = Field(default=0.75, description="CAI: kinematic-prior distance threshold (m)")
    rnd_state: Literal["full", "object"] | None = Field(
        default=None, description="RND only: which state the bonus sees"
    )
    rnd: RNDSettings = Field(default_factory=RNDSettings)
    w1: float | None = Field(default=None, description="task-reward weight; null takes the task's w1")
    w2b: float = Field(default=40.0, description="base CAI weight w2,b (-)")
    w3: float = Field(default=-5e-3, description="action-rate regulariser weight (-)")
    w4: float = Field(default=10.0, description="RND weight (-)")
    w5: float = Field(default=0.01, description="heuristic weight (-)")
    alpha1: float = Field(default=12e-5, description="CAI threshold above which w2 grows (-)")
    alpha2: PositiveFloat = Field(default=1.5e-6, description="CAI scaling rate of w2 (-)")
    noise_beta: Annotated[float, Field(ge=0, le=2)] = Field(
        default=0.5, description="colored action noise exponent: 0 white, 1 pink (-)"
    )

    # Fields only some bonus types read. In the content hash, a method whose bonus does not read one
    # carries its default instead, so `--set method.sigma=0.3` over an experiment retrains the CAI
    # methods and finds the heuristics' and RND's runs as they were.
    bonus_only: ClassVar[dict[str, str]] = {
        "K": "cai",
        "action_deviation": "cai",
        "sigma": "cai",
        "eps_p": "cai",
        "w2b": "cai",
        "alpha1": "cai",
        "alpha2": "cai",
        "rnd": "rnd",
        "w4": "rnd",
        "w5": "heuristic",
    }

    def unread_fields(self) -> list[str]:
        """The fields this method's bonus type never reads (see bonus_only)."""
        return [name for name, bonus in self.bonus_only.items() if bonus != self.bonus]

    @model_validator(mode="after")
    def _bonus_fields(self) -> MethodSpec:
        if self.bonus == "cai" and self.dynamics is None:
            raise ValueError("bonus 'cai' needs dynamics: one of kinematic, learned, residual")
        if self.bonus != "cai" and self.dynamics is not None:
            raise ValueError(f"dynamics is only for bonus 'cai', not {self.bonus!r}")
        if self.bonus == "rnd" and self.rnd_state is None:
            raise ValueError("bonus 'rnd' needs rnd_state: one of full, object")
        if self.bonus != "rnd" and self.rnd_state is not None:
            raise ValueError(f"rnd_state is only for bonus 'rnd', not {self.bonus!r}")
        return self
