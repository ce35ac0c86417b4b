"""The public API documents its arguments and results (Google style: ``Args:``, ``Returns:``).

Every public function, class and method defined in the modules below has a docstring; one that
takes arguments has an ``Args:`` section (a class may hold its constructor's), one that returns a
value a ``Returns:`` section. The modules are those of issue 15's "imports" branch; the lead adds
the others' modules (``solve``, ``denoc``, ``closed_loop``, ...) after the merge.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import textwrap

import pytest

MODULES = (
    "rapm_pin",
    "rapm_pin.arrays",
    "rapm_pin.mechanism",
    "rapm_pin.trajectory",
    "rapm_pin.online",
    "rapm_pin.simulation",
    "rapm_pin.friction_work",
    "rapm_pin.sanity",
    "rapm_pin.urdf",
    "rapm_pin.viz",
    "rapm_pin.outputs",
    "rapm_pin.reports",
    "rapm_pin.plots",
    "rapm_pin.io",
    "rapm_pin.validation",
    "rapm_pin.benchmark",
    "rapm_pin.cli",
    "rapm_pin.paper",
    "rapm_pin.identification",
    "rapm_pin.identification.base_parameters",
    "rapm_pin.identification.consistent",
    "rapm_pin.identification.estimation",
    "rapm_pin.identification.excitation",
    "rapm_pin.identification.mechanism_toml",
    "rapm_pin.identification.parameters",
    "rapm_pin.identification.regressor",
    "rapm_pin.identification.regressor_denoc",
    "rapm_pin.identification.regressor_pinocchio",
    "rapm_pin.identification.run",
)
#: ``rp.*`` names that live in the modules above (the rest of ``rapm_pin.__all__`` is others')
OWN_EXPORTS = (
    "Mechanism",
    "Trajectory",
    "incisor_to_task",
    "load_mechanism",
    "read_incisor_csv",
    "read_trajectory_csv",
    "reference_mechanism_path",
    "reference_trajectory",
    "trajectory_from_samples",
    "write_trajectory_csv",
)


def _returns_value(fn) -> bool:
    """Whether the function's own body has a ``return <value>`` (not None)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    top = tree.body[0]
    stack = list(ast.iter_child_nodes(top))
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue  # nested scopes return for themselves
        if isinstance(node, ast.Return) and node.value is not None:
            if not (isinstance(node.value, ast.Constant) and node.value.value is None):
                return True
        stack.extend(ast.iter_child_nodes(node))
    return False


def _arguments(fn) -> list[str]:
    return [p for p in inspect.signature(fn).parameters if p not in ("self", "cls")]


def _problems(fn, where: str, owner_doc: str = "") -> list[str]:
    doc = inspect.getdoc(fn) or ""
    if not doc:
        return [f"{where}: no docstring"]
    out = []
    args_doc = owner_doc if fn.__name__ == "__init__" and "Args:" in owner_doc else doc
    if _arguments(fn) and "Args:" not in args_doc:
        out.append(f"{where}: no Args section")
    if fn.__name__ != "__init__" and _returns_value(fn) and "Returns:" not in doc:
        out.append(f"{where}: no Returns section")
    return out


def public_api(module_name: str):
    """``(qualified name, object, owner class or None)`` of what ``module_name`` defines."""
    module = importlib.import_module(module_name)
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module_name:
            continue
        if module_name == "rapm_pin.cli" and name.startswith("cmd_"):
            continue  # argparse handlers of one namespace argument; ``rapm X --help`` is their doc
        if inspect.isfunction(obj):
            yield f"{module_name}.{name}", obj, None
        elif inspect.isclass(obj):
            yield f"{module_name}.{name}", obj, None
            for attr, member in vars(obj).items():
                if attr.startswith("_") and attr not in ("__init__", "__call__"):
                    continue
                if isinstance(member, (classmethod, staticmethod)):
                    member = member.__func__
                if isinstance(member, property) or hasattr(member, "attrname"):
                    fget = getattr(member, "fget", None) or getattr(member, "func", None)
                    yield f"{module_name}.{name}.{attr}", fget, "property"
                elif inspect.isfunction(member) and member.__qualname__.startswith(name + "."):
                    yield f"{module_name}.{name}.{attr}", member, obj


@pytest.mark.parametrize("module_name", MODULES)
def test_public_callables_have_args_and_returns(module_name):
    problems = []
    for where, obj, owner in public_api(module_name):
        if inspect.isclass(obj):
            if not inspect.getdoc(obj):
                problems.append(f"{where}: no docstring")
        elif owner == "property":
            if not (obj.__doc__ or "").strip():
                problems.append(f"{where}: no docstring")
        elif inspect.isfunction(obj):
            if obj.__name__ == "__init__" and obj.__code__.co_filename == "<string>":
                continue  # generated by @dataclass: the class documents its fields
            owner_doc = inspect.getdoc(owner) if owner is not None else ""
            problems += _problems(obj, where, owner_doc or "")
    assert not problems, "\n".join(problems)


def test_own_exports_are_checked():
    """Each ``rp.*`` name of this branch is defined in a module of ``MODULES``."""
    import rapm_pin as rp

    for name in OWN_EXPORTS:
        assert name in rp.__all__
        assert getattr(rp, name).__module__ in MODULES, name


def test_the_checker_flags_a_missing_section():
    def documented(x):
        """Twice ``x``.

        Args:
            x: a number.

        Returns:
            ``2 x``.
        """
        return 2 * x

    def undocumented(x):
        """Twice ``x``."""
        return 2 * x

    def no_result(x):
        """Print ``x``.

        Args:
            x: anything.
        """
        print(x)

    assert _problems(documented, "documented") == []
    assert _problems(undocumented, "u") == ["u: no Args section", "u: no Returns section"]
    assert _problems(no_result, "n") == []
