"""The package's import structure: every module imports on its own, and nothing imports in a circle.

The graph is read from the source with ``ast``: the module-level ``import`` / ``from`` statements
(function-local imports are the heavy optional dependencies and do not count; ``if
TYPE_CHECKING:`` blocks never run). ``python tests/test_imports.py`` prints it.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import rapm_pin

PACKAGE = Path(rapm_pin.__file__).resolve().parent
NAME = "rapm_pin"


def modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> source file."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join((NAME, *parts))] = path
    return out


def _module_level(body):
    """The import statements a module runs when it is imported (``TYPE_CHECKING`` excluded)."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            test = ast.unparse(node.test)
            if test not in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
                yield from _module_level(node.body)
            yield from _module_level(node.orelse)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody, *(h.body for h in node.handlers)):
                yield from _module_level(block)


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules its module-level imports need.

    A module's own parent packages are already being imported when it runs, so they are an edge
    only where the module reads a name from one (``from . import __version__``).
    """
    mods = modules()
    graph = {}
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets = set()
        for node in _module_level(ast.parse(path.read_text(), str(path)).body):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
                continue
            base = package.split(".")
            if node.level:
                base = base[: len(base) - node.level + 1]
                base = [*base, *node.module.split(".")] if node.module else base
            else:
                base = node.module.split(".")
            base = ".".join(base)
            subs = {f"{base}.{a.name}" for a in node.names} & mods.keys()
            targets |= subs
            # ``from . import kinematics`` needs the (already importing) parent package only;
            # ``from . import __version__`` reads a name that its ``__init__`` must have defined
            if len(subs) < len(node.names) or not name.startswith(base + "."):
                targets.add(base)
        graph[name] = {t for t in targets if t in mods and t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle ``[a, b, ..., a]`` of ``graph``, or None (depth-first search)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_the_package_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 30  # the whole package was read
    assert graph["rapm_pin.kernels.params"] >= {"rapm_pin.kernels.chains", "rapm_pin.sanity"}
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_find_cycle_finds_one():
    """The checker itself: a circle two steps long is found, a chain is not one."""
    assert find_cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_mechanism_does_not_use_kinematics():
    """``mechanism`` (parameters, validation) sits below ``kinematics``, not beside it."""
    graph = import_graph()
    assert "rapm_pin.kinematics" in graph
    seen, todo = set(), ["rapm_pin.mechanism"]
    while todo:
        n = todo.pop()
        seen.add(n)
        todo.extend(graph[n] - seen)
    assert not any(n.startswith("rapm_pin.kinematics") for n in seen), sorted(seen)


def _import_alone(name: str) -> tuple[str, int, str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PACKAGE.parent), *sys.path]))
    r = subprocess.run(
        [sys.executable, "-c", f"import {name}"], capture_output=True, text=True, env=env
    )
    return name, r.returncode, r.stderr.strip()[-500:]


def test_every_module_imports_in_a_fresh_interpreter():
    """No module depends on another having been imported first (import order, partial init)."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_import_alone, sorted(modules())))
    failed = [(name, err) for name, rc, err in results if rc != 0]
    assert not failed, failed


@pytest.mark.parametrize("name", ["rapm_pin.mechanism", "rapm_pin.cli"])
def test_light_modules_do_not_load_the_heavy_dependencies(name):
    """The CLI starts without Pinocchio, matplotlib, meshcat or scipy's heavy subpackages."""
    heavy = ["pinocchio", "matplotlib", "meshcat", "scipy.interpolate", "scipy.optimize"]
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            f"import sys, {name}; print([m for m in {heavy!r} if m in sys.modules])",
        ],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=os.pathsep.join([str(PACKAGE.parent), *sys.path])),
        check=True,
    )
    assert r.stdout.strip() == "[]"


if __name__ == "__main__":
    g = import_graph()
    width = max(map(len, g))
    for mod in sorted(g):
        short = sorted(t.removeprefix(f"{NAME}.") for t in g[mod])
        print(f"{mod.removeprefix(NAME + '.') or NAME:<{width - len(NAME)}} -> {', '.join(short)}")
    print("cycle:", find_cycle(g))
