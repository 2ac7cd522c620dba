"""Loading a LowLevelSpec from `registry/lowlevel/<robot>.yaml`: a profile, then dotted overrides.

The spec models live in caiman.spec.lowlevel (importable by the simulator); this module reads the
built-in files through caiman.catalog, so it sits on the catalog's layer.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from caiman.catalog import builtin_roots, load_yaml
from caiman.errors import SpecError, from_validation_error
from caiman.spec.lowlevel import LowLevelProfile, LowLevelSpec


def lowlevel_dir() -> Path:
    """The built-in folder of low-level specs (registry/lowlevel in a checkout or the wheel's copy)."""
    return builtin_roots()["tasks"].parent / "lowlevel"


def lowlevel_path(robot: str) -> Path:
    """The built-in spec file of a robot; unknown robots list the known ones."""
    path = lowlevel_dir() / f"{robot}.yaml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in lowlevel_dir().glob("*.yaml"))) or "none"
        raise SpecError(f"robot {robot!r}", f"no low-level spec; known: {known}")
    return path


def load_lowlevel(
    robot: str, profile: str | None = None, overrides: dict[str, Any] | None = None
) -> LowLevelSpec:
    """The built-in spec of `robot` with a profile and dotted overrides applied."""
    return load_lowlevel_spec(lowlevel_path(robot), profile, overrides)


def load_lowlevel_spec(
    path: str | Path, profile: str | None = None, overrides: dict[str, Any] | None = None
) -> LowLevelSpec:
    """Validate a low-level spec YAML file; `profile` picks one of its `profiles:`, `overrides` are
    dotted paths (e.g. {"train.num_envs": 64}) applied last. Any error is one SpecError line."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise SpecError(source, "no such file")
    data = load_yaml(path)
    raw_profiles = data.pop("profiles", None) or {}
    if not isinstance(raw_profiles, dict):
        raise SpecError(source, "must be a mapping of profile name -> {description, set}", "profiles")
    profiles: dict[str, LowLevelProfile] = {}
    for name, body in raw_profiles.items():
        profiles[str(name)] = _validate(LowLevelProfile, body or {}, source, f"profiles.{name}")
    where = source
    if profile is not None and profile != "default":
        if profile not in profiles:
            known = ", ".join(["default", *sorted(profiles)])
            raise SpecError(f"profile {profile!r}", f"unknown profile of {source}; known: {known}")
        data = _apply_dotted(data, profiles[profile].set, source, f"profiles.{profile}.set")
        data["profile"] = profile
        where = f"{source} (profile {profile})"
    if overrides:
        data = _apply_dotted(data, overrides, "--set", "")
        where = f"{where} (with --set)"
    return _validate(LowLevelSpec, data, where, "")


def profile_names(path: str | Path) -> list[str]:
    """The profiles a spec file offers ('default' first)."""
    raw = load_yaml(Path(path)).get("profiles") or {}
    return ["default", *sorted(map(str, raw))] if isinstance(raw, dict) else ["default"]


def _validate(model, data: Any, source: str, prefix: str):
    if not isinstance(data, dict):
        raise SpecError(source, f"expected a mapping, got {type(data).__name__}", prefix or None)
    try:
        return model.model_validate(data)
    except ValidationError as err:
        err._caiman_model = model  # type: ignore[attr-defined]
        raise from_validation_error(source, err, prefix) from None


def _apply_dotted(data: dict, overrides: dict[str, Any], source: str, where: str) -> dict:
    """A copy of the raw mapping with dotted paths set; missing intermediate mappings are created
    (validation then rejects unknown fields with the allowed ones)."""
    out = copy.deepcopy(data)
    for key, value in overrides.items():
        parts = str(key).split(".")
        field = f"{where}.{key}" if where else str(key)
        if not all(parts):
            raise SpecError(source, "expected a dotted path such as train.num_envs", field)
        node = out
        for part in parts[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise SpecError(source, "cannot set a field inside a non-mapping value", field)
            node = child
        node[parts[-1]] = copy.deepcopy(value)
    return out
