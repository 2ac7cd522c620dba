"""TrainSpec: PPO, networks, action handling, dynamics training and the evaluation budget."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from caiman.spec.base import (
    MAX_ENVS,
    MAX_EPISODES,
    MAX_ITERATIONS,
    MAX_STEPS,
    MAX_TRANSITIONS,
    MEMORY_SHARE,
    HiddenDims,
    PositiveFloat,
    PositiveInt,
    Strict,
)
from caiman.spec.memory import memory_estimate, memory_problem

# --------------------------------------------------------------------------- training


def backend_conflict(backend: str, device: str) -> str | None:
    """The rule that spans the physics backend and the device (cuda needs warp), in one place: RunSpec
    applies it, and caiman.sim.backend.check_available (make_env, `caiman bench env`). None when they
    fit, else why the device does not fit, for the caller to name its own device field."""
    if device == "cuda" and backend != "warp":
        return f"cuda needs backend warp, not {backend!r}; allowed with {backend}: cpu"
    return None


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
        default="adaptive",
        description="adaptive: the KL rule of desired_kl; fixed: learning_rate throughout. The paper "
        "profiles' defaults: fixed at 3e-4 (diagnosis rungs E2, E2c: the adaptive rate sat at its 1e-5 floor)",
    )
    init_noise_std: PositiveFloat = Field(
        default=1.0,
        description="initial action std (-). The paper profiles' defaults: 0.5 with train.action.bound tanh "
        "(diagnosis rungs E1, E1b, E1c, reports/diagnosis/README.md); the default is the first "
        "reproduction's, so its runs keep their identity",
    )


class NetworkSpec(Strict):
    """Actor and critic MLPs."""

    actor_hidden_dims: HiddenDims = Field(default_factory=lambda: [128, 128, 128])
    critic_hidden_dims: HiddenDims = Field(default_factory=lambda: [128, 128, 128])
    activation: Literal["elu", "relu", "tanh"] = Field(default="elu", description="hidden-layer activation")
    obs_normalization: bool = Field(
        default=True,
        description="running mean/std normalisation of the actor's and critic's inputs (rsl-rl's "
        "EmpiricalNormalization); Isaac Lab's navigation task has it off, and so do the paper profiles' "
        "defaults (diagnosis rungs E2, E2c)",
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
        "the env; tanh: the mean is L*tanh(mu/L) (inside the limits), samples still clipped. The paper "
        "profiles' defaults: tanh with ppo.init_noise_std 0.5 (diagnosis rungs E1, E1b, E1c: no method lost, "
        "CAIMAN and RND-object learned single_object on every seed); the default is the first reproduction's",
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
    backend: Literal["mujoco", "warp"] = Field(
        default="mujoco",
        description="physics backend of the training and evaluation envs: mujoco (MuJoCo's C library, "
        "batched on CPU threads) or warp (MuJoCo Warp, float32, the planar base or the Go2; needs the warp "
        "extra). Evaluation GIFs are always rendered with mujoco",
    )
    device: Literal["cpu", "cuda"] = Field(
        default="cpu",
        description="torch/warp device of the envs, PPO, CAI and the dynamics learner: cuda needs "
        "backend warp and a CUDA GPU (untested)",
    )

    hash_neutral: ClassVar[dict[str, Any]] = {
        "action": {"bound": "clip", "rate_penalty_on": "command"},
        "backend": "mujoco",
        "device": "cpu",
    }

    @model_validator(mode="after")
    def _fits_in_memory(self) -> TrainSpec:
        problem = memory_problem(memory_estimate(self))
        if problem:
            raise PydanticCustomError("memory", "{problem}", {"problem": problem})
        return self
