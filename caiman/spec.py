"""Spec models: tasks, methods, training budgets, experiments and fully resolved runs.

Every model forbids unknown fields and is immutable; units are in the field descriptions.
A RunSpec is the unit of work: one (task, method, train, seed, profile), hashed by content.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

PositiveFloat = Annotated[float, Field(gt=0)]
PositiveInt = Annotated[int, Field(gt=0)]


class Strict(BaseModel):
    """Base: unknown fields are errors, instances are frozen, numbers are not coerced from strings."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, validate_default=True)


def _check_range(value: tuple[float, float]) -> tuple[float, float]:
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError("bounds must be finite")
    if lo > hi:
        raise ValueError(f"lower bound {lo} exceeds upper bound {hi}")
    return value


Range = Annotated[tuple[float, float], Field(description="[low, high], inclusive")]


# --------------------------------------------------------------------------- task


class PoseRange(Strict):
    """Uniform ranges of a planar pose."""

    x: Range = Field(description="x range in the world frame (m)")
    y: Range = Field(description="y range in the world frame (m)")
    yaw: Range = Field(default=(0.0, 0.0), description="yaw range (rad)")

    _ranges = field_validator("x", "y", "yaw")(_check_range)


class ObjectSpec(Strict):
    """The pushed object: a box sliding on the ground, or a cart on two fixed wheels and two casters."""

    kind: Literal["box", "cart"] = Field(description="box: slides; cart: rolls along its wheels")
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = Field(
        description="extent (length x, width y, height z) in the object frame (m)"
    )
    mass: PositiveFloat = Field(description="nominal mass (kg)")
    friction: Annotated[float, Field(ge=0)] = Field(
        description="Coulomb coefficient against the ground (box: any direction; cart: sideways, across the wheels) (-)"
    )
    rolling_friction: Annotated[float, Field(ge=0)] = Field(
        default=0.03, description="cart only: resistance coefficient along the wheels' rolling direction (-)"
    )


class WallSpec(Strict):
    """A fixed wall: a box centred at (x, y), its length along its own x axis after yaw."""

    x: float = Field(description="centre x (m)")
    y: float = Field(description="centre y (m)")
    yaw: float = Field(default=0.0, description="rotation about z (rad); 0 puts the length along world x")
    length: PositiveFloat = Field(description="length (m)")
    thickness: PositiveFloat = Field(default=0.1, description="thickness (m)")
    height: PositiveFloat = Field(default=0.5, description="height (m)")


class FixedTarget(Strict):
    """One target position for every episode."""

    kind: Literal["fixed"] = "fixed"
    xy: tuple[float, float] = Field(description="target object position (m)")


class AreaTarget(Strict):
    """A target sampled uniformly in an axis-aligned rectangle at every reset."""

    kind: Literal["area"] = "area"
    x: Range = Field(description="x range of the target (m)")
    y: Range = Field(description="y range of the target (m)")

    _ranges = field_validator("x", "y")(_check_range)


class RandomizationSpec(Strict):
    """Per-env domain randomisation, drawn at every reset."""

    object_mass: Range | None = Field(default=None, description="object mass range (kg); null: nominal")
    object_friction: Range | None = Field(
        default=None, description="object friction range (-); null: nominal"
    )

    @field_validator("object_mass", "object_friction")
    @classmethod
    def _nonnegative(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        if value is None:
            return value
        _check_range(value)
        if value[0] < 0:
            raise ValueError("bounds must be >= 0")
        return value


class CommandLimits(Strict):
    """Symmetric limits of the HL command (base velocity in the robot frame)."""

    vx: PositiveFloat = Field(default=1.0, description="forward speed limit |vx| (m/s)")
    vy: PositiveFloat = Field(default=0.6, description="lateral speed limit |vy| (m/s)")
    wz: PositiveFloat = Field(default=1.2, description="yaw rate limit |wz| (rad/s)")


def check_divides(*steps: tuple[str, float, float]) -> None:
    """Each (name, small, big): `small` must fit into `big` a whole number (>= 1) of times."""
    for name, small, big in steps:
        ratio = big / small
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"{name}={small} must divide {big} a whole number of times")


class TaskSpec(Strict):
    """A pushing task: the scene, the initial state distribution, timing and success."""

    name: str = Field(description="task name (the YAML file's stem)")
    description: str = ""
    robot: Literal["planar", "go2"] = Field(
        default="planar", description="low level: planar base or Go2 legs"
    )
    object: ObjectSpec
    walls: list[WallSpec] = Field(default_factory=list)
    target: FixedTarget | AreaTarget = Field(discriminator="kind")
    robot_init: PoseRange = Field(description="initial robot pose range")
    object_init: PoseRange = Field(description="initial object pose range")
    hl_dt: PositiveFloat = Field(default=0.2, description="high-level control step (s)")
    ll_dt: PositiveFloat = Field(default=0.02, description="low-level control step (s)")
    physics_dt: PositiveFloat = Field(default=0.01, description="MuJoCo timestep (s); divides ll_dt")
    episode_s: PositiveFloat = Field(default=20.0, description="episode length (s)")
    success_threshold: PositiveFloat = Field(
        description="eps_s: success when the object-target distance is below it at the episode's end (m)"
    )
    w1: float = Field(description="task-reward weight w1 (Table II: 15 single object, 40 with walls)")
    randomization: RandomizationSpec = Field(default_factory=RandomizationSpec)
    command_limits: CommandLimits = Field(default_factory=CommandLimits)

    @model_validator(mode="after")
    def _timing(self) -> TaskSpec:
        check_divides(
            ("ll_dt", self.ll_dt, self.hl_dt),
            ("physics_dt", self.physics_dt, self.ll_dt),
            ("hl_dt", self.hl_dt, self.episode_s),
        )
        return self

    @property
    def episode_steps(self) -> int:
        """HL steps per episode (100 for 20 s at 0.2 s)."""
        return round(self.episode_s / self.hl_dt)

    @property
    def ll_per_hl(self) -> int:
        return round(self.hl_dt / self.ll_dt)

    @property
    def physics_per_ll(self) -> int:
        return round(self.ll_dt / self.physics_dt)


# --------------------------------------------------------------------------- method


class RNDSettings(Strict):
    """Random network distillation (rsl-rl's RND extension)."""

    learning_rate: PositiveFloat = Field(default=1e-3, description="predictor learning rate (-)")
    num_outputs: PositiveInt = Field(default=16, description="embedding size (-)")
    predictor_hidden_dims: list[PositiveInt] = Field(default_factory=lambda: [64, 64])
    target_hidden_dims: list[PositiveInt] = Field(default_factory=lambda: [64, 64])
    state_normalization: bool = True
    reward_normalization: bool = False


class MethodSpec(Strict):
    """An exploration method and its reward coefficients (Table II)."""

    name: str = Field(description="method name (the YAML file's stem)")
    label: str = Field(default="", description="name in figures and legends")
    description: str = ""
    bonus: Literal["cai", "rnd", "heuristic", "none"] = Field(description="the intrinsic bonus")
    dynamics: Literal["kinematic", "learned", "residual"] | None = Field(
        default=None, description="CAI only: prior alone, MLP alone, or prior + residual MLP"
    )
    K: int = Field(default=64, ge=2, description="CAI: number of sampled achievable velocities (-)")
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


# --------------------------------------------------------------------------- training


class PPOSpec(Strict):
    """rsl-rl PPO hyper-parameters."""

    learning_rate: PositiveFloat = 1e-3
    num_learning_epochs: PositiveInt = 5
    num_mini_batches: PositiveInt = 4
    clip_param: PositiveFloat = 0.2
    gamma: Annotated[float, Field(gt=0, le=1)] = 0.99
    lam: Annotated[float, Field(ge=0, le=1)] = 0.95
    value_loss_coef: PositiveFloat = 1.0
    entropy_coef: Annotated[float, Field(ge=0)] = 0.01
    max_grad_norm: PositiveFloat = 1.0
    desired_kl: PositiveFloat = 0.01
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    init_noise_std: PositiveFloat = Field(default=1.0, description="initial action std (-)")


class NetworkSpec(Strict):
    """Actor and critic MLPs."""

    actor_hidden_dims: list[PositiveInt] = Field(default_factory=lambda: [128, 128, 128])
    critic_hidden_dims: list[PositiveInt] = Field(default_factory=lambda: [128, 128, 128])
    activation: Literal["elu", "relu", "tanh"] = "elu"


class DynamicsTrainSpec(Strict):
    """Online training of the learned dynamics (residual or full MLP)."""

    hidden_dims: list[PositiveInt] = Field(default_factory=lambda: [64, 64])
    # [64, 64] and ReLU, not [128, 128] and ELU: CAI evaluates this MLP on N x K = 16k inputs per HL
    # step (cai_share 0.36 -> see `caiman bench cai`), and a planar object's residual is a smooth, low-
    # dimensional function. ReLU, not ELU: CAI evaluates this MLP on N x K = 16k inputs per HL step, where ELU's expm1 took a
    # third of the CAI estimate (profiled at 256 envs).
    activation: Literal["relu", "elu", "tanh"] = "relu"
    learning_rate: PositiveFloat = 1e-3
    batch_size: PositiveInt = Field(default=1024, description="transitions per gradient step (-)")
    updates_per_iteration: Annotated[int, Field(ge=0)] = Field(
        default=4, description="gradient steps after each PPO iteration (-)"
    )
    buffer_size: PositiveInt = Field(default=200_000, description="replay buffer capacity (transitions)")
    warmup_transitions: Annotated[int, Field(ge=0)] = Field(
        default=2048, description="no training until the buffer holds this many (transitions)"
    )


class TrainSpec(Strict):
    """The training budget of one run."""

    iterations: PositiveInt = Field(default=1500, description="PPO iterations (-)")
    steps_per_iteration: PositiveInt = Field(default=10, description="HL steps per env per iteration (-)")
    num_envs: PositiveInt = Field(default=128, description="parallel training simulations (-)")
    eval_interval: PositiveInt = Field(default=100, description="iterations between evaluations (-)")
    eval_episodes: PositiveInt = Field(default=800, description="episodes per evaluation (-)")
    eval_num_envs: PositiveInt = Field(default=200, description="parallel evaluation simulations (-)")
    checkpoint_interval: PositiveInt = Field(default=50, description="iterations between checkpoints (-)")
    ppo: PPOSpec = Field(default_factory=PPOSpec)
    policy: NetworkSpec = Field(default_factory=NetworkSpec)
    dynamics: DynamicsTrainSpec = Field(default_factory=DynamicsTrainSpec)


# --------------------------------------------------------------------------- experiment


class ProfileSpec(Strict):
    """A named budget applied on top of an experiment (paper, smoke, ...)."""

    description: str = ""
    seeds: list[int] | None = Field(default=None, description="replaces the experiment's seeds")
    iterations: int | dict[str, PositiveInt] | None = Field(
        default=None, description="iterations for every task, or per task name (-)"
    )
    set: dict[str, Any] = Field(
        default_factory=dict, description="dotted overrides: task.*, method.*, train.*"
    )

    @field_validator("iterations")
    @classmethod
    def _positive(cls, value: int | dict | None) -> int | dict | None:
        if isinstance(value, int) and value <= 0:
            raise ValueError("must be > 0")
        return value


class GroupSpec(Strict):
    """Tasks x methods run with the experiment's seeds."""

    tasks: list[str] = Field(min_length=1)
    methods: list[str] = Field(min_length=1)
    variant: str | None = Field(default=None, description="label of the runs (default: the method name)")
    residual_from: str | None = Field(
        default=None, description="initialise the residual from the registered model of this task"
    )
    residual_run_in: str | None = Field(
        default=None,
        description="pin the residual to the version registered by this experiment's run of "
        "residual_from with the same method, seed and profile (default: the newest version)",
    )
    set: dict[str, Any] = Field(default_factory=dict, description="dotted overrides for this group")

    @model_validator(mode="after")
    def _pin_needs_source(self) -> GroupSpec:
        if self.residual_run_in is not None and self.residual_from is None:
            raise ValueError("residual_run_in needs residual_from")
        return self


class ExperimentSpec(Strict):
    """A sweep: groups of (task, method) x seeds, per-task iteration counts, profiles."""

    name: str
    description: str = ""
    seeds: list[int] = Field(min_length=1)
    groups: list[GroupSpec] = Field(min_length=1)
    iterations: dict[str, PositiveInt] = Field(default_factory=dict, description="per task (-)")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted overrides for every run")
    profiles: dict[str, ProfileSpec] = Field(
        default_factory=dict, description="per-experiment additions to the registry's profiles"
    )
    default_profile: str = Field(default="paper", description="the profile used when none is given")

    @field_validator("seeds")
    @classmethod
    def _distinct(cls, seeds: list[int]) -> list[int]:
        if len(set(seeds)) != len(seeds):
            raise ValueError("seeds must be distinct")
        return seeds


# --------------------------------------------------------------------------- run


RUN_ALIAS_PREFIX = "run:"


def run_alias(spec_hash: str) -> str:
    """The residual alias naming the version registered by the run with spec hash `spec_hash`."""
    return f"{RUN_ALIAS_PREFIX}{spec_hash}"


def aliased_run(alias: str) -> str | None:
    """The spec hash a `run:<hash>` alias names; None for `latest` and `seed<k>`."""
    return alias[len(RUN_ALIAS_PREFIX) :] if alias.startswith(RUN_ALIAS_PREFIX) else None


class RunSpec(Strict):
    """One fully resolved run. Its hash is the identity used for dedup and resume."""

    experiment: str = Field(description="the experiment it belongs to (not part of the hash)")
    profile: str
    variant: str = Field(description="label: the method name, or the group's variant")
    seed: int
    task: TaskSpec
    method: MethodSpec
    train: TrainSpec
    residual_from: str | None = Field(default=None, description="source task of a pretrained residual")
    residual_alias: str = Field(
        default="latest",
        description="registered version to start from: latest, seed<k>, or run:<hash> (the version "
        "that run registered)",
    )

    @model_validator(mode="after")
    def _consistent(self) -> RunSpec:
        if self.method.w1 is None:
            raise ValueError("method.w1 must be resolved (RunSpec.resolve fills it from the task)")
        if self.residual_from is not None and self.method.dynamics != "residual":
            raise ValueError("residual_from needs a method with dynamics 'residual'")
        return self

    @property
    def hash(self) -> str:
        """Stable content hash (12 hex digits) of everything that changes the run's result."""
        return spec_hash(self.model_dump(mode="json", exclude={"experiment"}))

    @property
    def run_name(self) -> str:
        return f"{self.task.name}/{self.variant}/s{self.seed}"


def spec_hash(data: Any) -> str:
    """sha256 of canonical JSON (sorted keys, no whitespace, floats in repr), first 12 hex digits."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:12]
