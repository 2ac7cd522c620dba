"""Spec models: tasks, methods, training budgets, experiments and fully resolved runs.

Every model forbids unknown fields and is immutable; units are in the field descriptions.
A RunSpec is the unit of work: one (task, method, train, seed, profile), hashed by content.
"""

from __future__ import annotations

from caiman.spec.base import (  # noqa: F401
    BOOL_NOT_NUMBER,
    MAX_ENVS,
    MAX_EPISODES,
    MAX_ITERATIONS,
    MAX_K,
    MAX_LAYERS,
    MAX_STEPS,
    MAX_TRANSITIONS,
    MAX_WIDTH,
    MEMORY_ENV,
    MEMORY_SHARE,
    HiddenDims,
    PositiveFloat,
    PositiveInt,
    Range,
    Strict,
    check_range,
    reject_bool_numbers,
)
from caiman.spec.experiment import (  # noqa: F401
    ExperimentSpec,
    GroupSpec,
    ProfileSpec,
)
from caiman.spec.memory import (  # noqa: F401
    SIM_BYTES_PER_ENV,
    format_bytes,
    memory_estimate,
    memory_limit,
    memory_problem,
    physical_memory,
)
from caiman.spec.method import (  # noqa: F401
    MethodSpec,
    RNDSettings,
)
from caiman.spec.run import (  # noqa: F401
    RUN_ALIAS_PREFIX,
    RunSpec,
    aliased_run,
    hashed_dump,
    run_alias,
    spec_hash,
)
from caiman.spec.task import (  # noqa: F401
    AreaTarget,
    ArenaSpec,
    CommandLimits,
    FixedTarget,
    ObjectSpec,
    PoseRange,
    RandomizationSpec,
    TaskSpec,
    WallSpec,
    check_divides,
)
from caiman.spec.train import (  # noqa: F401
    ActionSpec,
    DynamicsTrainSpec,
    NetworkSpec,
    PPOSpec,
    TrainSpec,
)
