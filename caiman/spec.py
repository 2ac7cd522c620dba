"""Spec models: tasks, methods, training budgets, experiments and fully resolved runs.

Every model forbids unknown fields and is immutable; units are in the field descriptions.
A RunSpec is the unit of work: one (task, method, train, seed, profile), hashed by content.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import types
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, field_validator, model_validator
from pydantic_core import PydanticCustomError

from caiman.errors import SpecError

PositiveFloat = Annotated[float, Field(gt=0)]
PositiveInt = Annotated[int, Field(gt=0)]

# Size bounds: far above any sensible run, low enough that no single field asks for an absurd
# allocation; the run's estimated memory as a whole is checked as well (see `memory_problem`).
MAX_ENVS = 1 << 20  # parallel simulations (training or evaluation)
MAX_STEPS = 100_000  # HL steps per env per PPO iteration
MAX_ITERATIONS = 10_000_000  # PPO iterations
MAX_EPISODES = 10_000_000  # evaluation episodes
MAX_WIDTH = 8192  # units of one hidden layer
MAX_LAYERS = 16  # hidden layers of one MLP
MAX_K = 4096  # CAI samples per state (its memory grows with K^2)
MAX_TRANSITIONS = 100_000_000  # replay buffer capacity / dynamics batch size
MEMORY_SHARE = 0.75  # the most of physical memory (or the cgroup's limit) a run's estimate may take
MEMORY_ENV = "CAIMAN_MAX_MEMORY_GB"  # replaces that limit (GiB; inf: none)
HiddenDims = Annotated[
    list[Annotated[int, Field(gt=0, le=MAX_WIDTH)]],
    Field(max_length=MAX_LAYERS, description=f"hidden layer sizes: at most {MAX_LAYERS} of 1..{MAX_WIDTH}"),
]


def _bare(annotation: Any) -> Any:
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    return annotation


def _union_members(annotation: Any) -> tuple | None:
    return get_args(annotation) if get_origin(annotation) in (Union, types.UnionType) else None


def _wants_number(annotation: Any) -> bool:
    """Whether a field of this type takes an int or a float, and no bool (pydantic would coerce one)."""
    members = [_bare(m) for m in (_union_members(_bare(annotation)) or (annotation,))]
    return any(m in (int, float) for m in members) and not any(m is bool or m is Any for m in members)


def _bool_at(annotation: Any, value: Any, where: str = "") -> str | None:
    """Where in `value` a bool stands for a number of `annotation` ('' for `value` itself), or None."""
    annotation = _bare(annotation)
    if isinstance(value, bool):
        return where if _wants_number(annotation) else None
    members = _union_members(annotation)
    if members is not None:
        return next((w for m in members if (w := _bool_at(m, value, where)) is not None), None)
    origin, args = get_origin(annotation), get_args(annotation)
    if isinstance(value, dict) and origin is dict and len(args) == 2:
        items = [(f"{where}.{k}" if where else str(k), args[1], v) for k, v in value.items()]
    elif isinstance(value, list | tuple) and origin in (list, tuple) and args:
        kinds = args if origin is tuple and args[-1] is not Ellipsis else itertools.repeat(args[0])
        items = [(f"{where}[{i}]", t, v) for i, (t, v) in enumerate(zip(kinds, value, strict=False))]
    else:
        return None
    return next((w for at, t, v in items if (w := _bool_at(t, v, at)) is not None), None)


BOOL_NOT_NUMBER = "Input should be a number, not a boolean (YAML reads true/false/yes/no/on/off as booleans)"


def reject_bool_numbers(cls: type[BaseModel], data: Any) -> Any:
    """Model before-validator: a bool (YAML true/false/yes/no/on/off) where an int or a float is
    expected is an error, where pydantic's lax mode would take it as 1 or 0. Model-level (a field
    before-validator is not allowed on a union's discriminator): the error's ctx names the field
    (`field`, e.g. size[1]), which caiman.errors.from_validation_error appends to the path."""
    if isinstance(data, dict):
        for name, field in cls.model_fields.items():
            if name in data and (where := _bool_at(field.annotation, data[name], name)) is not None:
                raise PydanticCustomError(
                    "bool_not_number", "{field}: {problem}", {"field": where, "problem": BOOL_NOT_NUMBER}
                )
    return data


class Strict(BaseModel):
    """Base: unknown fields are errors, instances are frozen, numbers are not coerced from strings.

    `hash_neutral` maps a field added after runs were made to the value that reproduces the
    behaviour before it existed: at that value the field is left out of the content hash, so
    earlier runs keep their identity; any other value (the new default included) is hashed.
    """

    # allow_inf_nan=False: NaN and +-inf (YAML .nan/.inf, "nan" strings) are errors in every float field
    model_config = ConfigDict(
        extra="forbid", frozen=True, strict=False, validate_default=True, allow_inf_nan=False
    )
    hash_neutral: ClassVar[dict[str, Any]] = {}

    # bools are not numbers in any int or float field (lax mode alone would read true as 1)
    _no_bool_numbers = model_validator(mode="before")(reject_bool_numbers)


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


class ArenaSpec(Strict):
    """An axis-aligned box the object must stay in; leaving it ends the episode as a failure."""

    x: Range = Field(description="x range the object's centre may take (m)")
    y: Range = Field(description="y range the object's centre may take (m)")

    _ranges = field_validator("x", "y")(_check_range)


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


# --------------------------------------------------------------------------- training


class PPOSpec(Strict):
    """rsl-rl PPO hyper-parameters."""

    learning_rate: PositiveFloat = Field(
        default=1e-3, description="Adam step size; the start value under the adaptive schedule (-)"
    )
    num_learning_epochs: PositiveInt = Field(default=5, description="passes over each rollout (-)")
    num_mini_batches: PositiveInt = Field(
        default=4, description="minibatches per pass; each holds num_envs x steps / this samples (-)"
    )
    clip_param: PositiveFloat = Field(default=0.2, description="PPO ratio clip epsilon (-)")
    gamma: Annotated[float, Field(gt=0, le=1)] = Field(default=0.99, description="discount per HL step (-)")
    lam: Annotated[float, Field(ge=0, le=1)] = Field(default=0.95, description="GAE lambda (-)")
    value_loss_coef: PositiveFloat = Field(default=1.0, description="value-loss weight (-)")
    entropy_coef: Annotated[float, Field(ge=0)] = Field(default=0.01, description="entropy bonus weight (-)")
    max_grad_norm: PositiveFloat = Field(default=1.0, description="gradient-norm clip (-)")
    desired_kl: PositiveFloat = Field(
        default=0.01,
        description="adaptive schedule: the LR is divided by 1.5 when the KL exceeds 2x this, multiplied "
        "by 1.5 below half of it, within [1e-5, 1e-2] (rsl-rl) (-)",
    )
    schedule: Literal["adaptive", "fixed"] = Field(
        default="adaptive", description="adaptive: the KL rule of desired_kl; fixed: learning_rate throughout"
    )
    init_noise_std: PositiveFloat = Field(
        default=1.0,
        description="initial action std (-). Diagnosis rung E1 (reports/diagnosis/README.md): 0.5 with "
        "train.action.bound tanh let CAIMAN learn single_object on every seed; not adopted as the default "
        "until it is checked for the other methods",
    )


class NetworkSpec(Strict):
    """Actor and critic MLPs."""

    actor_hidden_dims: HiddenDims = Field(default_factory=lambda: [128, 128, 128])
    critic_hidden_dims: HiddenDims = Field(default_factory=lambda: [128, 128, 128])
    activation: Literal["elu", "relu", "tanh"] = Field(default="elu", description="hidden-layer activation")
    obs_normalization: bool = Field(
        default=True,
        description="running mean/std normalisation of the actor's and critic's inputs (rsl-rl's "
        "EmpiricalNormalization); Isaac Lab's navigation task has it off",
    )

    hash_neutral: ClassVar[dict[str, Any]] = {"obs_normalization": True}


class ActionSpec(Strict):
    """How the HL policy's Gaussian becomes a command, and what the action-rate penalty sees.

    There is no unclipped choice: the env always clips commands to task.command_limits, the range
    the low levels are built or trained for (the planar base's velocity actuators clamp to it too).
    """

    bound: Literal["clip", "tanh"] = Field(
        default="clip",
        description="clip: an unbounded Gaussian mean, each sample clipped to the command limits L in "
        "the env; tanh: the mean is L*tanh(mu/L) (inside the limits), samples still clipped. Diagnosis rung "
        "E1: tanh with ppo.init_noise_std 0.5 was the only arm whose every CAIMAN seed learned single_object "
        "with commands off their limits; not the default until checked for the other methods",
    )
    rate_penalty_on: Literal["command", "action"] = Field(
        default="command",
        description="w3's |a - a_prev|^2 on the clipped command the env executed, or on the policy's "
        "sampled action before clipping (Isaac Lab's action_rate_l2 uses the raw action)",
    )


class DynamicsTrainSpec(Strict):
    """Online training of the learned dynamics (residual or full MLP)."""

    hidden_dims: HiddenDims = Field(default_factory=lambda: [64, 64])
    # [64, 64] and ReLU, not [128, 128] and ELU: CAI evaluates this MLP on N x K = 16k inputs per HL
    # step at 256 envs (see `caiman bench cai`), where ELU's expm1 took a third of the CAI estimate;
    # a planar object's residual is a smooth, low-dimensional function.
    activation: Literal["relu", "elu", "tanh"] = Field(default="relu", description="hidden-layer activation")
    learning_rate: PositiveFloat = Field(default=1e-3, description="Adam step size (-)")
    batch_size: PositiveInt = Field(
        default=1024,
        le=MAX_TRANSITIONS,
        description=f"transitions per gradient step, at most {MAX_TRANSITIONS:.0e} (-)",
    )
    updates_per_iteration: Annotated[int, Field(ge=0)] = Field(
        default=4, description="gradient steps after each PPO iteration (-)"
    )
    buffer_size: PositiveInt = Field(
        default=200_000,
        le=MAX_TRANSITIONS,
        description=f"replay buffer capacity, at most {MAX_TRANSITIONS:.0e}, allocated up front: 68 bytes each, "
        "counted in the run's memory estimate (transitions)",
    )
    warmup_transitions: Annotated[int, Field(ge=0)] = Field(
        default=2048, description="no training until the buffer holds this many (transitions)"
    )
    output_init: Literal["zero", "default"] = Field(
        default="zero",
        description="the MLP's last layer at the start: zero (a fresh residual is the prior, a fresh "
        "learned model predicts no motion and so a CAI of exactly 0) or PyTorch's default random init",
    )

    hash_neutral: ClassVar[dict[str, Any]] = {"output_init": "zero"}


class TrainSpec(Strict):
    """The training budget of one run."""

    iterations: PositiveInt = Field(
        default=1500, le=MAX_ITERATIONS, description=f"PPO iterations, at most {MAX_ITERATIONS:.0e} (-)"
    )
    steps_per_iteration: PositiveInt = Field(
        default=10,
        le=MAX_STEPS,
        description=f"HL steps per env per iteration, at most {MAX_STEPS} (-); the rollout holds "
        "num_envs x steps_per_iteration transitions, counted in the memory estimate",
    )
    num_envs: PositiveInt = Field(
        default=128,
        le=MAX_ENVS,
        description=f"parallel training simulations, at most {MAX_ENVS} (-); the run's estimated memory "
        f"(simulation, rollout, networks, CAI, replay buffer) must stay within {MEMORY_SHARE:.0%} of "
        "physical memory (caiman.spec.memory_problem)",
    )
    eval_interval: PositiveInt = Field(default=100, description="iterations between evaluations (-)")
    eval_episodes: PositiveInt = Field(
        default=800, le=MAX_EPISODES, description=f"episodes per evaluation, at most {MAX_EPISODES:.0e} (-)"
    )
    eval_num_envs: PositiveInt = Field(
        default=200,
        le=MAX_ENVS,
        description=f"parallel evaluation simulations, at most {MAX_ENVS} (-); counted in the memory estimate",
    )
    checkpoint_interval: PositiveInt = Field(default=50, description="iterations between checkpoints (-)")
    ppo: PPOSpec = Field(default_factory=PPOSpec)
    policy: NetworkSpec = Field(default_factory=NetworkSpec)
    action: ActionSpec = Field(default_factory=ActionSpec)
    dynamics: DynamicsTrainSpec = Field(default_factory=DynamicsTrainSpec)

    hash_neutral: ClassVar[dict[str, Any]] = {"action": {"bound": "clip", "rate_penalty_on": "command"}}

    @model_validator(mode="after")
    def _fits_in_memory(self) -> TrainSpec:
        problem = memory_problem(memory_estimate(self))
        if problem:
            raise PydanticCustomError("memory", "{problem}", {"problem": problem})
        return self


# --------------------------------------------------------------------------- memory

# Simulation memory per env: MuJoCo state rows, bound fields and the env's own arrays. Measured
# ~4 KiB per planar env (16384 envs, after a few steps); go2 (22 qpos, 18 qvel, the low-level MLP
# run per env) assumed 4x that. Both doubled to stay on the high side.
SIM_BYTES_PER_ENV = {"planar": 8 << 10, "go2": 32 << 10}
_F32 = 4


def _mlp_params(n_in: int, dims: list[int], n_out: int) -> int:
    sizes = [n_in, *dims, n_out]
    return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def memory_estimate(
    train: Any,
    task: TaskSpec | None = None,
    method: MethodSpec | None = None,
    *,
    robot: str | None = None,
    obs: int | None = None,
    actions: int = 3,
) -> list[tuple[str, int, str]]:
    """The bytes a run allocates that grow with its spec, by part: (part, bytes, what drives it).

    On the high side (float32 tensors, every observation group stored in the rollout, a few
    temporaries per tensor); fixed costs (the libraries, one MjData per thread) are left out.
    Without a task and a method it counts the parts every run has (planar, no walls, no CAI, no
    replay buffer), so a training budget refused alone would be refused in any run. `train` is a
    TrainSpec or anything with its num_envs, steps_per_iteration, ppo and policy (the low level's, with
    its robot, policy observation width `obs` and `actions`)."""
    robot = robot or (task.robot if task is not None else "planar")
    walls = len(task.walls) if task is not None else 0
    n, t = train.num_envs, train.steps_per_iteration
    n_eval = min(getattr(train, "eval_num_envs", 0), train.eval_episodes)
    policy_in, full_in = obs or 17 + 3 * walls, 64 + 3 * walls
    # per env step: policy, critic, state, object and full observations; action, mean, std; 6 scalars
    per_step = 2 * policy_in + 12 + 2 + full_in + 3 * actions + 6
    parts = [
        (
            "simulation",
            (n + n_eval) * SIM_BYTES_PER_ENV.get(robot, SIM_BYTES_PER_ENV["go2"]),
            f"num_envs={n}" + (f" + eval_num_envs={n_eval}" if n_eval else ""),
        ),
        ("rollout", n * t * per_step * _F32, f"num_envs x steps_per_iteration={t}"),
    ]
    minibatch = -(-n * t // train.ppo.num_mini_batches)
    pol = train.policy
    params = _mlp_params(policy_in, pol.actor_hidden_dims, actions) + _mlp_params(
        policy_in, pol.critic_hidden_dims, 1
    )
    acts = minibatch * (sum(pol.actor_hidden_dims) + sum(pol.critic_hidden_dims) + 2 * policy_in)
    cai = method is not None and method.bonus == "cai"
    learned = cai and method.dynamics in ("learned", "residual")
    if method is not None and method.bonus == "rnd":
        r = method.rnd
        params += _mlp_params(full_in, r.predictor_hidden_dims, r.num_outputs)
        params += _mlp_params(full_in, r.target_hidden_dims, r.num_outputs)
        acts += minibatch * (sum(r.predictor_hidden_dims) + sum(r.target_hidden_dims))
    if learned:
        d = train.dynamics
        params += _mlp_params(32, d.hidden_dims, 2)
        acts += d.batch_size * (sum(d.hidden_dims) + 32)
    # parameters: weights, gradients and Adam's two moments; activations: output, pre-activation, gradient
    parts.append(("networks", 4 * _F32 * params + 3 * _F32 * acts, "hidden dims, PPO mini-batch size"))
    if cai:
        k = method.K
        nbytes = n * k * k * 4 * _F32  # the K x K distances of every env and three temporaries of that size
        if learned:
            nbytes += n * k * (2 * max(train.dynamics.hidden_dims, default=0) + 32) * _F32
        parts.append(("CAI", nbytes, f"num_envs x method.K^2 = {n} x {k}^2"))
    if learned:
        size = train.dynamics.buffer_size
        parts.append(("replay buffer", size * 17 * _F32, f"train.dynamics.buffer_size={size}"))
    return parts


def format_bytes(n: float) -> str:
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    i = 0
    while n >= 1024 and i < len(units) - 1:
        n, i = n / 1024, i + 1
    return f"{n:.0f} {units[i]}" if i == 0 else f"{n:.1f} {units[i]}"


@functools.cache
def physical_memory() -> int | None:
    """Bytes of physical memory, or the cgroup's limit when lower; None where unknown."""
    try:
        total: int | None = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = None
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(path).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            total = int(text) if total is None else min(total, int(text))
    return total


def memory_limit() -> tuple[float, str]:
    """The most bytes a run's estimate may take, and where that limit comes from."""
    raw = os.environ.get(MEMORY_ENV, "").strip()
    if raw:
        try:
            gib = float(raw)
        except ValueError:
            gib = math.nan
        if not gib > 0:
            raise SpecError(MEMORY_ENV, f"expected a positive number of GiB (inf: no limit), got {raw!r}")
        return gib * 2**30, f"{MEMORY_ENV}={raw}"
    total = physical_memory()
    if total is None:
        return math.inf, "physical memory unknown"
    return (
        MEMORY_SHARE * total,
        f"{MEMORY_SHARE:.0%} of {format_bytes(total)} physical memory; {MEMORY_ENV} overrides",
    )


def memory_problem(parts: list[tuple[str, int, str]]) -> str | None:
    """Why a run with these parts (memory_estimate) does not fit, or None when it does."""
    total = sum(nbytes for _, nbytes, _ in parts)
    limit, where = memory_limit()
    if total <= limit:
        return None
    ranked = sorted(parts, key=lambda p: -p[1])
    big = [p for i, p in enumerate(ranked) if i == 0 or p[1] >= total / 10]  # the parts that matter
    shown = ", ".join(f"{name} {format_bytes(nbytes)} ({why})" for name, nbytes, why in big)
    return f"estimated memory {format_bytes(total)} is above the limit of {format_bytes(limit)} ({where}): {shown}"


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

    tasks: list[str] = Field(min_length=1, description="task names of the catalog")
    methods: list[str] = Field(min_length=1, description="method names of the catalog")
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

    name: str = Field(description="experiment name (the YAML file's stem)")
    description: str = Field(default="", description="one line for listings and the MLflow experiment")
    seeds: list[int] = Field(min_length=1, description="the seeds every group runs, distinct")
    groups: list[GroupSpec] = Field(min_length=1, description="tasks x methods, with their overrides")
    iterations: dict[str, PositiveInt] = Field(
        default_factory=dict, description="PPO iterations per task (-)"
    )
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

    @model_validator(mode="after")
    def _fits_in_memory(self) -> RunSpec:
        """The whole run's estimate (the task's robot and walls, the method's CAI and replay buffer):
        a SpecError naming the run, since no single field or file is at fault."""
        problem = memory_problem(memory_estimate(self.train, self.task, self.method))
        if problem:
            raise SpecError(f"{self.experiment}: {self.task.name} x {self.method.name}", problem)
        return self

    @property
    def hash(self) -> str:
        """Stable content hash (12 hex digits) of everything that changes the run's result."""
        return spec_hash(hashed_dump(self, exclude={"experiment"}))

    @property
    def run_name(self) -> str:
        return f"{self.task.name}/{self.variant}/s{self.seed}"


def hashed_dump(model: BaseModel, exclude: set[str] | None = None) -> dict[str, Any]:
    """model_dump(mode="json") without the fields that sit at their hash-neutral (legacy) value, and
    with a method's unread fields at their defaults (MethodSpec.bonus_only)."""
    data = model.model_dump(mode="json", exclude=exclude)
    _drop_neutral(model, data)
    return data


def _default_dump(model: BaseModel, name: str) -> Any:
    """A field's default value as model_dump(mode="json") writes it."""
    info = type(model).model_fields[name]
    value = info.get_default(call_default_factory=True)
    return TypeAdapter(info.annotation).dump_python(value, mode="json")


def _drop_neutral(model: Any, data: Any) -> None:
    if isinstance(model, BaseModel) and isinstance(data, dict):
        if isinstance(model, MethodSpec):
            for name in model.unread_fields():
                if name in data:
                    data[name] = _default_dump(model, name)
        neutral = getattr(type(model), "hash_neutral", {})
        for name in list(data):
            value = getattr(model, name, None)
            if name in neutral and data[name] == neutral[name]:
                del data[name]
            else:
                _drop_neutral(value, data[name])
    elif isinstance(model, (list, tuple)) and isinstance(data, list):
        for item, dumped in zip(model, data, strict=False):
            _drop_neutral(item, dumped)


def spec_hash(data: Any) -> str:
    """sha256 of canonical JSON (sorted keys, no whitespace, floats in repr), first 12 hex digits."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:12]
