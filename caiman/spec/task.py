"""TaskSpec: a pushing task's scene, object, walls, target, randomisation and timing."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from caiman.spec.base import PositiveFloat, Range, Strict, check_range

# --------------------------------------------------------------------------- task


class PoseRange(Strict):
    """Uniform ranges of a planar pose."""

    x: Range = Field(description="x range in the world frame (m)")
    y: Range = Field(description="y range in the world frame (m)")
    yaw: Range = Field(default=(0.0, 0.0), description="yaw range (rad)")

    _ranges = field_validator("x", "y", "yaw")(check_range)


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
    ground_friction: Literal["isotropic", "axis_aligned"] = Field(
        default="isotropic",
        description=(
            "box only: shape of the set of ground-friction forces (magnitude mu*m*g, N). isotropic: mu*m*g "
            "against a slide at any heading (6 frictionloss rows 30 deg apart, a regular 12-gon within 3.5 % "
            "of a circle); axis_aligned: mu*m*g on the world x and y slide joints, a square, so a box sliding "
            "at 45 deg to the axes meets sqrt(2) times the force (the model before this field existed)"
        ),
    )

    # runs made before ground_friction existed used the axis-aligned model: leave that value out of hashes
    hash_neutral: ClassVar[dict[str, Any]] = {"ground_friction": "axis_aligned"}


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

    kind: Literal["fixed"] = Field(default="fixed", description="selects this target type")
    xy: tuple[float, float] = Field(description="target object position (m)")


class AreaTarget(Strict):
    """A target sampled uniformly in an axis-aligned rectangle at every reset."""

    kind: Literal["area"] = Field(default="area", description="selects this target type")
    x: Range = Field(description="x range of the target (m)")
    y: Range = Field(description="y range of the target (m)")

    _ranges = field_validator("x", "y")(check_range)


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
        check_range(value)
        if value[0] < 0:
            raise ValueError("bounds must be >= 0")
        return value


class ArenaSpec(Strict):
    """An axis-aligned box the object must stay in; leaving it ends the episode as a failure."""

    x: Range = Field(description="x range the object's centre may take (m)")
    y: Range = Field(description="y range the object's centre may take (m)")

    _ranges = field_validator("x", "y")(check_range)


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
    description: str = Field(default="", description="one line for listings")
    robot: Literal["planar", "go2"] = Field(
        default="planar", description="low level: planar base or Go2 legs"
    )
    object: ObjectSpec
    walls: list[WallSpec] = Field(default_factory=list, description="fixed walls (none: an open floor)")
    target: FixedTarget | AreaTarget = Field(
        discriminator="kind", description="where the object must go: fixed, or drawn in an area per reset"
    )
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
    arena: ArenaSpec | None = Field(
        default=None,
        description="object out-of-bounds termination: an object whose centre leaves this box ends its "
        "episode at once, as a failure and a true terminal (no value bootstrap); null: episodes end by "
        "timeout only",
    )

    hash_neutral: ClassVar[dict[str, Any]] = {"arena": None}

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
