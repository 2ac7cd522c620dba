"""MuJoCo Warp for caiman.sim.warp.env: the kernel cache, the imports, buffer sizing constants and
the model fields that domain randomisation makes per-world. The only modules importing warp are here."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import warp as wp

from caiman.sim import scene
from caiman.spec import TaskSpec

_REPO = Path(__file__).resolve().parents[3]
if (
    wp.config.kernel_cache_dir is None
    and "WARP_CACHE_PATH" not in os.environ
    and (_REPO / "pyproject.toml").exists()
):
    wp.config.kernel_cache_dir = str(_REPO / ".cache" / "warp")  # warp adds its version: .cache/warp/1.20.1

# no start-up banner or line per cached kernel module on stdout (`--json` output stays JSON);
# warnings and errors still print
wp.config.log_level = wp.LOG_WARNING

import mujoco_warp as mjw  # noqa: E402  (after the cache location and log level are set)

# overflows that drop contacts or constraint rows: the world's physics is wrong from then on
_BAD_OVERFLOW = sum(
    int(mjw.OverflowType[f]) for f in ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD")
)
_CONTACTS_PER_PAIR = 8  # box-box
_ROWS_PER_CONTACT = 4  # pyramidal cone, condim 3
# physics rows that determine the next steps (mjSTATE_INTEGRATION without plugins and userdata)
_STATE_FIELDS = (
    "time qpos qvel act qacc_warmstart ctrl qfrc_applied xfrc_applied eq_active mocap_pos mocap_quat"
)


def randomized_fields(task: TaskSpec, model: mujoco.MjModel) -> list[str]:
    """Model fields written per world by the randomisation, and the constants derived from them
    (set_const writes each at worldid % rows: unbatched, every world's value would land in row 0)."""
    r, m = task.randomization, model
    if r.object_mass is None and r.object_friction is None:
        return []
    fields = ["body_mass", "body_inertia", "body_subtreemass", "body_invweight0", "dof_invweight0"]
    fields.append("actuator_acc0")
    if task.object.kind == "box":
        fields.append("dof_frictionloss")
        if scene.object_friction_tendons(m).size:
            fields.append("tendon_frictionloss")
    else:
        fields += ["actuator_forcerange", "actuator_biasprm"]
    if m.ntendon:
        fields.append("tendon_invweight0")
    return fields
