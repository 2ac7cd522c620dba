"""The module graph of caiman/ has no import cycle, and the light modules stay light.

The graph is read with `ast` from the source: every `import` and `from ... import`, at module level or
inside a function (a function-level import that closes a cycle still couples the two modules; it
only hides the cycle from the interpreter). Importing `a.b.c` from outside `a.b` also runs the
packages `a` and `a.b`, so those count as imported too (a module inside `a.b` only runs after the
package has started, so its own packages do not). The layering itself is import-linter's (`lint-imports`, pyproject.toml).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def module_names(root: Path) -> dict[str, Path]:
    """{dotted module name: file} of every .py file of the package at `root` (packages by their __init__)."""
    names = {}
    for file in sorted(root.rglob("*.py")):
        parts = file.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = file
    return names


def _imported(node: ast.AST, module: str, is_package: bool) -> list[str]:
    """The dotted names an import statement asks for (a `from X import y` asks for X.y and X)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if not isinstance(node, ast.ImportFrom):
        return []
    base = node.module or ""
    if node.level:  # relative: resolved against the importing module's package
        package = module.split(".") if is_package else module.split(".")[:-1]
        anchor = package[: len(package) - (node.level - 1)]
        base = ".".join([*anchor, base] if base else anchor)
    return [base, *(f"{base}.{alias.name}" for alias in node.names)]


def import_graph(root: Path) -> dict[str, set[str]]:
    """{module: the package's modules it imports}, over every import in the file."""
    names = module_names(root)
    graph: dict[str, set[str]] = {m: set() for m in names}
    for module, file in names.items():
        tree = ast.parse(file.read_text(), filename=str(file))
        for node in ast.walk(tree):
            for target in _imported(node, module, file.name == "__init__.py"):
                parts = target.split(".")
                for k in range(1, len(parts) + 1):  # the module and every package above it
                    prefix = ".".join(parts[:k])
                    own_package = module.startswith(prefix + ".")
                    if prefix in names and prefix != module and not (own_package and k < len(parts)):
                        graph[module].add(prefix)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_the_cycle_finder_finds_function_level_and_package_cycles(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from pkg.sub.b import B\n")  # an eager package hub
    (pkg / "a.py").write_text("def f():\n    from pkg import c\n")
    (pkg / "sub" / "b.py").write_text("from .. import a\nB = 1\n")
    (pkg / "c.py").write_text("import pkg.sub.b\n")
    (pkg / "d.py").write_text("from pkg.sub import b\n")
    found = cycles(import_graph(pkg))
    assert found == [["pkg.a", "pkg.c", "pkg.sub", "pkg.sub.b"]]


def test_caiman_has_no_import_cycle() -> None:
    graph = import_graph(REPO / "caiman")
    assert len(graph) > 50 and "caiman.sim.backend" in graph["caiman.learn.trainer"]
    assert cycles(graph) == []


def _loads(code: str) -> set[str]:
    """Which of torch, rsl_rl, mlflow and mujoco a fresh interpreter holds after `code`."""
    check = f"{code}\nimport sys\nprint(sorted(m for m in ('torch', 'rsl_rl', 'mlflow', 'mujoco') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", check], cwd=REPO, capture_output=True, text=True, check=True)
    return set(ast.literal_eval(out.stdout.strip().splitlines()[-1]))


def test_the_specs_and_the_go2_model_import_without_torch() -> None:
    assert "torch" not in _loads("import caiman.spec, caiman.sim.robots.go2")
    assert not _loads("import caiman.spec, caiman.spec.lowlevel, caiman.catalog")


def test_a_sweep_driver_checks_cpu_runs_without_torch() -> None:
    """The driver resolves specs and checks their backends before spawning workers: for cpu runs
    that costs no torch import (1-2 s per `caiman sweep` or `caiman run` start on 2 cores)."""
    code = (
        "from caiman.catalog import Catalog\n"
        "from caiman.orchestrate.expand import expand\n"
        "from caiman.orchestrate.execute import check_backends\n"
        "check_backends(expand(Catalog(), 'smoke', 'smoke'))"
    )
    assert "torch" not in _loads(code)


def test_checkpoint_files_need_no_rsl_rl() -> None:
    """A process that only writes or reads checkpoints (the kill-during-write test's writers)."""
    assert "rsl_rl" not in _loads("import caiman.learn.checkpoint")


def test_tracking_imports_neither_torch_nor_the_simulator() -> None:
    assert not {"torch", "mujoco", "rsl_rl"} & _loads("import caiman.track.run, caiman.track.models")
