"""The catalog of tasks, methods, profiles and experiments: YAML files found on a search path.

User folders (`--catalog DIR`, `CAIMAN_CATALOG`, `os.pathsep`-separated; `--registry` and
`CAIMAN_REGISTRY` are their old names and still work) are searched before the built-in catalog. A folder holds `tasks/`, `methods/`, `profiles/` and `experiments/`; the built-in
catalog keeps the first three under `registry/` and experiments under `experiments/`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from caiman.errors import SpecError, from_validation_error
from caiman.spec import ExperimentSpec, MethodSpec, ProfileSpec, TaskSpec

KINDS = ("tasks", "methods", "profiles", "experiments")
_MODELS: dict[str, type[BaseModel]] = {
    "tasks": TaskSpec,
    "methods": MethodSpec,
    "profiles": ProfileSpec,
    "experiments": ExperimentSpec,
}
M = TypeVar("M", bound=BaseModel)


def builtin_roots() -> dict[str, Path]:
    """Folders of the built-in catalog: the checkout (editable install) or the wheel's copy."""
    pkg = Path(__file__).resolve().parent
    for base, registry, experiments in (
        (pkg / "_catalog", "registry", "experiments"),
        (pkg.parent, "registry", "experiments"),
    ):
        if (base / registry).is_dir():
            roots = {k: base / registry / k for k in ("tasks", "methods", "profiles")}
            roots["experiments"] = base / experiments
            return roots
    raise RuntimeError(f"the built-in catalog is missing next to {pkg}")


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping names the same key twice (YAML would silently keep the last value)."""

    def __init__(self, key: Any, mark: yaml.Mark, first: yaml.Mark):
        self.key, self.first = key, first
        super().__init__(None, None, f"duplicate key {key!r} (first at line {first.line + 1})", mark)


class UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader (standard tags only, no Python objects) that refuses duplicate mapping keys.

    Keys merged in with `<<: *anchor` may be overridden, as YAML intends; two explicit keys may not."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, yaml.Mark] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable: the base constructor reports it
                    continue
                if first is not None:
                    raise DuplicateKeyError(key, key_node.start_mark, first)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep)


def parse_yaml(text: str) -> Any:
    """YAML text parsed safely with duplicate keys refused: the one parser for user YAML (catalog
    files, low-level specs, search spaces, `--set` values). Raises yaml.YAMLError."""
    return yaml.load(text, Loader=UniqueKeyLoader)  # safe: UniqueKeyLoader is a SafeLoader


def load_yaml(path: Path) -> dict[str, Any]:
    """A YAML mapping read with the safe loader; malformed files and duplicate keys raise SpecError
    naming the line."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(str(path), f"cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise SpecError(str(path), "not a text file (not UTF-8)") from None
    try:
        data = parse_yaml(text)
    except DuplicateKeyError as exc:
        mark = exc.problem_mark
        raise SpecError(str(path), f"line {mark.line + 1}, column {mark.column + 1}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SpecError(str(path), f"malformed YAML: {where}{problem}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise SpecError(str(path), f"expected a mapping at the top level, got {type(data).__name__}")
    return data


def validate(model: type[M], data: dict[str, Any], source: str) -> M:
    """Validate a mapping into `model`; the first error becomes one SpecError line."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        err._caiman_model = model  # type: ignore[attr-defined]
        raise from_validation_error(source, err) from None


@dataclass
class Catalog:
    """Named YAML specs on a search path, user folders first."""

    user_dirs: list[Path] = field(default_factory=list)

    @classmethod
    def from_env(cls, extra: list[Path] | None = None) -> Catalog:
        dirs = list(extra or [])
        from_env: dict[Path, str] = {}
        for var in ("CAIMAN_CATALOG", "CAIMAN_REGISTRY"):
            for p in os.environ.get(var, "").split(os.pathsep):
                if p:
                    from_env.setdefault(Path(p), var)
        dirs += [d for d in from_env if d not in dirs]
        for d in dirs:
            if not d.is_dir():
                raise SpecError("--catalog" if d in (extra or []) else from_env[d], f"not a folder: {d}")
        return cls(dirs)

    def folders(self, kind: str) -> list[Path]:
        return [d / kind for d in self.user_dirs] + [builtin_roots()[kind]]

    def names(self, kind: str) -> list[str]:
        """Every name of `kind` on the search path, sorted."""
        found: set[str] = set()
        for folder in self.folders(kind):
            if folder.is_dir():
                found.update(p.stem for p in folder.glob("*.yaml"))
        return sorted(found)

    def path(self, kind: str, name: str) -> Path:
        """The first file for `name`; unknown names list the known ones."""
        for folder in self.folders(kind):
            candidate = folder / f"{name}.yaml"
            if candidate.is_file():
                return candidate
        singular = kind.rstrip("s")
        known = ", ".join(self.names(kind)) or "none"
        raise SpecError(f"{singular} {name!r}", f"unknown {singular}; known: {known}")

    def load(self, kind: str, name_or_path: str) -> BaseModel:
        """Load and validate a spec by name, or (experiments) by a path to a YAML file."""
        as_path = Path(name_or_path)
        if name_or_path.endswith((".yaml", ".yml")) or as_path.is_file():
            if not as_path.is_file():
                raise SpecError(name_or_path, "no such file")
            path = as_path
        else:
            path = self.path(kind, name_or_path)
        data = load_yaml(path)
        name = data.setdefault("name", path.stem)
        if name != path.stem:
            raise SpecError(str(path), f"name {name!r} must equal the file's stem {path.stem!r}", "name")
        if kind == "profiles":
            data.pop("name")
        return validate(_MODELS[kind], data, str(path))

    def task(self, name: str) -> TaskSpec:
        return self.load("tasks", name)  # type: ignore[return-value]

    def method(self, name: str) -> MethodSpec:
        return self.load("methods", name)  # type: ignore[return-value]

    def profile(self, name: str) -> ProfileSpec:
        return self.load("profiles", name)  # type: ignore[return-value]

    def experiment(self, name_or_path: str) -> ExperimentSpec:
        return self.load("experiments", name_or_path)  # type: ignore[return-value]

    def source(self, kind: str, name_or_path: str) -> str:
        """The file a name resolves to, for error messages."""
        p = Path(name_or_path)
        return str(p) if p.is_file() else str(self.path(kind, name_or_path))
