"""LowLevelSpec: the Go2 velocity-tracking task and its PPO budget, validated from YAML.

One YAML file per robot (`registry/lowlevel/<robot>.yaml`) holds the default spec and a `profiles:`
block of named dotted overrides (e.g. `smoke` for a tiny budget); a non-default profile's policies are
registered (`lowlevel_model_name`) and reported apart from the default's, which is the one a Go2 HL
run uses. Models follow caiman.spec: unknown fields are errors, instances are frozen, units are in the
field descriptions; a bad value is one SpecError line naming the file and the field. The YAML
loader is caiman.lowlevel_catalog; this module imports nothing above caiman.spec, so the simulator
may use it.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_core import PydanticCustomError

from caiman.spec.base import (
    MAX_ENVS,
    MAX_EPISODES,
    MAX_ITERATIONS,
    MAX_STEPS,
    PositiveFloat,
    PositiveInt,
    Strict,
    check_range,
)
from caiman.spec.memory import memory_estimate, memory_problem
from caiman.spec.run import spec_hash
from caiman.spec.task import check_divides
from caiman.spec.train import NetworkSpec, PPOSpec

NonNegativeFloat = Annotated[float, Field(ge=0)]
Range = Annotated[tuple[float, float], Field(description="[low, high], inclusive")]

# Reward terms the env implements (caiman.sim.go2_velocity_terms.REWARDS), named as in Isaac Lab / mjlab.
REWARD_TERMS = (
    "track_lin_vel_xy_exp",
    "track_ang_vel_z_exp",
    "lin_vel_z_l2",
    "ang_vel_xy_l2",
    "flat_orientation_l2",
    "base_height_l2",
    "joint_torques_l2",
    "joint_acc_l2",
    "action_rate_l2",
    "joint_pos_limits",
    "feet_air_time",
    "stand_still",
    "termination",
)


def _check_optional_range(value: tuple[float, float] | None) -> tuple[float, float] | None:
    return value if value is None else check_range(value)


def _check_positive_range(value: tuple[float, float] | None) -> tuple[float, float] | None:
    if value is None:
        return value
    check_range(value)
    if value[0] <= 0:
        raise ValueError("bounds must be > 0")
    return value


class TimingSpec(Strict):
    """Control and physics rates, episode length."""

    control_dt: PositiveFloat = Field(default=0.02, description="policy step (s); the paper's LL step")
    physics_dt: PositiveFloat = Field(default=0.005, description="MuJoCo timestep (s); divides control_dt")
    episode_s: PositiveFloat = Field(default=20.0, description="episode length (s)")

    @model_validator(mode="after")
    def _divides(self) -> TimingSpec:
        check_divides(
            ("physics_dt", self.physics_dt, self.control_dt),
            ("control_dt", self.control_dt, self.episode_s),
        )
        return self

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.control_dt / self.physics_dt)

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return round(self.episode_s / self.control_dt)


class ControlSpec(Strict):
    """PD servos and the action: joint targets = nominal + action_scale * clip(action)."""

    kp: PositiveFloat = Field(default=25.0, description="PD stiffness of every joint (Nm/rad)")
    kd: NonNegativeFloat = Field(default=0.5, description="PD damping of every joint (Nms/rad)")
    action_scale: PositiveFloat = Field(default=0.25, description="joint target offset per unit action (rad)")
    action_clip: PositiveFloat = Field(default=100.0, description="actions are clipped to +-this (-)")
    nominal: Literal["holding", "standing"] = Field(
        default="holding",
        description="zero action: 'holding' (standing angles plus the PD sag, it stands) or 'standing' "
        "(the bare angles, under which the robot sits down)",
    )


class CommandSpec(Strict):
    """Base-velocity commands (robot frame), drawn uniformly per env and redrawn every few seconds."""

    vx: Range = Field(default=(-1.0, 1.0), description="forward speed range (m/s)")
    vy: Range = Field(default=(-0.6, 0.6), description="lateral speed range (m/s)")
    wz: Range = Field(default=(-1.2, 1.2), description="yaw rate range (rad/s)")
    resample_s: Range = Field(default=(3.0, 8.0), description="time between redraws, uniform per env (s)")
    standing_fraction: Annotated[float, Field(ge=0, le=1)] = Field(
        default=0.1, description="share of draws that are exactly zero (-)"
    )
    zero_below: NonNegativeFloat = Field(
        default=0.2, description="a draw with |(vx, vy)| below this has its (vx, vy) set to 0 (m/s)"
    )

    _ranges = field_validator("vx", "vy", "wz")(check_range)
    _resample = field_validator("resample_s")(_check_positive_range)


class RewardSpec(Strict):
    """Named reward terms and their weights; per-step reward = control_dt * sum(weight * term)."""

    weights: dict[str, float] = Field(description="reward term -> weight (-); terms not listed are off")
    tracking_sigma: PositiveFloat = Field(
        default=0.25, description="tracking kernels exp(-err^2 / sigma) ((m/s)^2, (rad/s)^2)"
    )
    air_time_threshold: NonNegativeFloat = Field(
        default=0.5, description="feet_air_time rewards (air time - this) at touch-down (s)"
    )
    base_height_target: PositiveFloat = Field(default=0.28, description="base_height_l2 target (m)")
    soft_joint_limit: Annotated[float, Field(gt=0, le=1)] = Field(
        default=0.9, description="joint_pos_limits penalises angles beyond this share of the range (-)"
    )
    only_positive: bool = Field(
        default=True, description="clip the per-step total (before termination) at 0, as legged_gym"
    )

    @field_validator("weights")
    @classmethod
    def _known(cls, weights: dict[str, float]) -> dict[str, float]:
        unknown = sorted(set(weights) - set(REWARD_TERMS))
        if unknown:
            raise ValueError(f"unknown reward term {unknown[0]!r}; known: {', '.join(REWARD_TERMS)}")
        for name, w in weights.items():
            if not math.isfinite(w):
                raise ValueError(f"weight of {name!r} must be finite")
        return weights


class RandomizationSpec(Strict):
    """Per-env domain randomisation, drawn at every reset, and random pushes; null turns a term off."""

    friction: Range | None = Field(default=(0.5, 1.25), description="foot and ground friction (-)")
    added_mass: Range | None = Field(default=(-1.0, 3.0), description="mass added to the base (kg)")
    pd_scale: Range | None = Field(default=(0.9, 1.1), description="factor on kp and kd (-)")
    push_interval_s: Range | None = Field(default=(15.0, 15.0), description="time between pushes (s)")
    push_velocity: NonNegativeFloat = Field(
        default=1.0, description="a push sets the base's world (vx, vy) uniform in +-this (m/s)"
    )

    _ranges = field_validator("added_mass")(_check_optional_range)
    _positive = field_validator("friction", "pd_scale", "push_interval_s")(_check_positive_range)


class NoiseSpec(Strict):
    """Uniform observation noise on the policy group, +-scale per entry (the critic sees clean values)."""

    lin_vel: NonNegativeFloat = Field(default=0.1, description="base linear velocity (m/s)")
    ang_vel: NonNegativeFloat = Field(default=0.2, description="base angular velocity (rad/s)")
    gravity: NonNegativeFloat = Field(default=0.05, description="projected gravity (-)")
    joint_pos: NonNegativeFloat = Field(default=0.01, description="joint angles (rad)")
    joint_vel: NonNegativeFloat = Field(default=1.5, description="joint velocities (rad/s)")


class TerminationSpec(Strict):
    """What ends an episode early (a fall); timeouts end it at episode_s."""

    trunk_contact: bool = Field(default=True, description="the trunk touches the ground")
    max_tilt: PositiveFloat | None = Field(
        default=1.2217, description="angle between the base's z axis and vertical above this (rad)"
    )
    min_base_height: PositiveFloat | None = Field(default=0.12, description="base height below this (m)")


class LowLevelTrainSpec(Strict):
    """The PPO budget."""

    num_envs: PositiveInt = Field(
        default=1024,
        le=MAX_ENVS,
        description=f"parallel training simulations, at most {MAX_ENVS} (-); the estimated memory of the "
        "run (simulation, rollout, networks) must fit in 75% of physical memory (caiman.spec.memory_problem)",
    )
    steps_per_iteration: PositiveInt = Field(
        default=24,
        le=MAX_STEPS,
        description=f"control steps per env per iteration, at most {MAX_STEPS} (-); counted in the memory estimate",
    )
    iterations: PositiveInt = Field(
        default=1500, le=MAX_ITERATIONS, description=f"PPO iterations, at most {MAX_ITERATIONS:.0e} (-)"
    )
    checkpoint_interval: PositiveInt = Field(default=50, description="iterations between checkpoints (-)")
    eval_episodes: Annotated[int, Field(ge=0, le=MAX_EPISODES)] = Field(
        default=128, description=f"episodes of the final evaluation (0: none), at most {MAX_EPISODES:.0e} (-)"
    )
    random_episode_start: bool = Field(
        default=True, description="start the envs at random episode phases (rsl-rl's init_at_random_ep_len)"
    )
    nthread: Annotated[int, Field(gt=0, le=4096)] | None = Field(
        default=None, description="MuJoCo and torch threads, at most 4096; null: all CPUs"
    )
    ppo: PPOSpec = Field(default_factory=PPOSpec)
    policy: NetworkSpec = Field(
        default_factory=lambda: NetworkSpec(
            actor_hidden_dims=[512, 256, 128], critic_hidden_dims=[512, 256, 128]
        )
    )

    @model_validator(mode="after")
    def _fits_in_memory(self) -> LowLevelTrainSpec:
        # Go2 policy observation: base velocities, gravity, command, 12 joint angles and velocities,
        # the last action (48); 12 joint actions
        problem = memory_problem(memory_estimate(self, robot="go2", obs=48, actions=12))
        if problem:
            raise PydanticCustomError("memory", "{problem}", {"problem": problem})
        return self


class LowLevelSpec(Strict):
    """A low-level locomotion task (velocity tracking on flat ground) and its training budget."""

    robot: Literal["go2"] = Field(description="robot model (caiman.sim.robots.go2)")
    description: str = ""
    profile: str = Field(default="default", description="the profile applied (set by the loader)")
    seed: int = Field(default=0, description="seed of the env, the networks and PPO")
    timing: TimingSpec = Field(default_factory=TimingSpec)
    control: ControlSpec = Field(default_factory=ControlSpec)
    commands: CommandSpec = Field(default_factory=CommandSpec)
    rewards: RewardSpec
    randomization: RandomizationSpec = Field(default_factory=RandomizationSpec)
    noise: NoiseSpec = Field(default_factory=NoiseSpec)
    termination: TerminationSpec = Field(default_factory=TerminationSpec)
    train: LowLevelTrainSpec = Field(default_factory=LowLevelTrainSpec)

    @property
    def hash(self) -> str:
        """Content hash (12 hex) of what changes the run; iterations, thread count and labels excluded,
        so that a run can be extended (more iterations) and resumed from its checkpoint."""
        data = self.model_dump(mode="json", exclude={"description", "profile"})
        data["train"].pop("iterations")
        data["train"].pop("nthread")
        return spec_hash(data)

    @property
    def model_name(self) -> str:
        """Name of the exported policy in the MLflow Model Registry (`lowlevel_model_name`)."""
        return lowlevel_model_name(self.robot, self.profile)


def lowlevel_model_name(robot: str, profile: str = "default") -> str:
    """The registered model of a robot's LL policies of one profile: `lowlevel-<robot>` for the default
    profile, `lowlevel-<robot>-<profile>` for any other (e.g. `lowlevel-go2-smoke`).

    The name is profile-scoped, not the alias, so that everything the registry offers stays within a
    profile: `latest` (the newest version), the `seed<k>` alias and `run:<hash>`. A Go2 HL run looks
    up `lowlevel-go2` only (caiman.orchestrate.lowlevel_policy), so a smoke policy never becomes its default."""
    return f"lowlevel-{robot}" if profile == "default" else f"lowlevel-{robot}-{profile}"


class LowLevelProfile(Strict):
    """Named dotted overrides on top of the spec (e.g. `train.num_envs: 32`)."""

    description: str = ""
    set: dict[str, Any] = Field(default_factory=dict, description="dotted path -> value")
