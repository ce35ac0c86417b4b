"""The public API documents and types its arguments and results (Google style, issue 15 item 5).

Every public function, class and method defined in a ``rapm_pin`` module has a docstring; one
that takes arguments has an ``Args:`` section (a class may hold its constructor's), one that
returns a value a ``Returns:`` section, one that raises an exception class by name a ``Raises:``
section naming it. Every argument of a public function or method is annotated, and so is its
result (``__init__`` returns nothing); every annotation evaluates, the names imported under
``TYPE_CHECKING`` included.

The modules are found by walking the package, so a new module is checked without being listed.
Left out, on purpose:

- ``rapm_pin.kernels.*`` and the ``@njit`` kernels of ``rapm_pin.friction``: numba compiles them
  for the argument types of each call (an annotation is not read), and their docstrings are
  prose for compiled functions (inputs, outputs written in place); they are not Python
  functions to ``inspect`` either;
- ``rapm_pin.cli``'s ``cmd_*`` handlers: argparse handlers of one namespace argument;
  ``rapm X --help`` is their documentation;
- the ``__init__`` that ``@dataclass`` generates: the class documents its fields.

``KNOWN_GAPS`` lists, exactly, the gaps left on purpose (none today): the tests fail on any gap
not listed and on any listed gap that was filled, so an entry needs a one-line reason beside it
and goes when the gap is filled.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import textwrap
import warnings
from pathlib import Path

import pytest

import rapm_pin

#: compiled numba kernels (see the module docstring)
EXCLUDED_PACKAGES = ("rapm_pin.kernels",)


def _modules() -> tuple[str, ...]:
    names = ["rapm_pin"]
    for info in pkgutil.walk_packages(rapm_pin.__path__, "rapm_pin."):
        if not any(info.name == p or info.name.startswith(p + ".") for p in EXCLUDED_PACKAGES):
            names.append(info.name)
    return tuple(sorted(names))


MODULES = _modules()

#: The gaps left on purpose, by module, as the checks word them (each with its reason); the
#: public API is documented and typed throughout, so there are none.
KNOWN_GAPS: dict[str, tuple[str, ...]] = {}


def _own_nodes(fn):
    """The AST nodes of the function's own body (nested functions and classes left out)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    stack = list(ast.iter_child_nodes(tree.body[0]))
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue  # nested scopes return and raise for themselves
        yield node
        stack.extend(ast.iter_child_nodes(node))


def _returns_value(fn) -> bool:
    """Whether the function's own body has a ``return <value>`` (not None)."""
    return any(
        isinstance(node, ast.Return)
        and node.value is not None
        and not (isinstance(node.value, ast.Constant) and node.value.value is None)
        for node in _own_nodes(fn)
    )


def _raised(fn) -> set[str]:
    """The exception classes the function's own body raises by name (``raise Name(...)``).

    A re-raise, a raise of a variable (an error built elsewhere) or of a method's result is the
    caller's to document; a class named here must appear in the ``Raises:`` section.
    """
    out = set()
    for node in _own_nodes(fn):
        if isinstance(node, ast.Raise) and node.exc is not None:
            exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(exc, ast.Name) and exc.id.endswith(("Error", "Exception")):
                out.add(exc.id)
    return out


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
    # a class may document its constructor's errors, as its arguments
    docs = (doc, owner_doc) if fn.__name__ == "__init__" else (doc,)
    raises_doc = "".join(d.partition("Raises:")[2] for d in docs)
    missing = sorted(e for e in _raised(fn) if e not in raises_doc)
    if missing:
        out.append(f"{where}: Raises section misses {', '.join(missing)}")
    return out


def _type_problems(fn, where: str) -> list[str]:
    """``"<where>: untyped a, b"`` for unannotated arguments, ``"...: untyped result"``."""
    signature = inspect.signature(fn)
    untyped = [
        name
        for name, p in signature.parameters.items()
        if name not in ("self", "cls") and p.annotation is inspect.Parameter.empty
    ]
    out = [f"{where}: untyped {', '.join(untyped)}"] if untyped else []
    if fn.__name__ != "__init__" and signature.return_annotation is inspect.Signature.empty:
        out.append(f"{where}: untyped result")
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


def module_problems(module_name: str) -> list[str]:
    """Every missing docstring, section and annotation of ``module_name``'s public API."""
    problems = []
    for where, obj, owner in public_api(module_name):
        if inspect.isclass(obj):
            if not inspect.getdoc(obj):
                problems.append(f"{where}: no docstring")
        elif owner == "property":
            if not (obj.__doc__ or "").strip():
                problems.append(f"{where}: no docstring")
            problems += _type_problems(obj, where)
        elif inspect.isfunction(obj):
            if obj.__name__ == "__init__" and obj.__code__.co_filename == "<string>":
                continue  # generated by @dataclass: the class documents its fields
            owner_doc = inspect.getdoc(owner) if owner is not None else ""
            problems += _problems(obj, where, owner_doc or "")
            problems += _type_problems(obj, where)
    return problems


@pytest.mark.parametrize("module_name", MODULES)
def test_public_callables_are_documented_and_typed(module_name):
    problems = set(module_problems(module_name))
    known = {f"{module_name}.{gap}" for gap in KNOWN_GAPS.get(module_name, ())}
    new = sorted(problems - known)
    filled = sorted(known - problems)
    # after a merge that changed the module's API, the message gives the entry to paste
    entry = "".join(f"\n    {p[len(module_name) + 1 :]!r}," for p in sorted(problems))
    hint = f"\nKNOWN_GAPS[{module_name!r}] of today's code: ({entry}\n)" if problems else ""
    message = "".join(
        f"\n{title}:\n" + "\n".join(items)
        for title, items in (("new (document and annotate)", new), ("filled", filled))
        if items
    )
    assert not new and not filled, message + hint


def _hint_namespace(module) -> dict:
    """The module's globals with its ``if TYPE_CHECKING:`` imports run (the names hints use)."""
    namespace = dict(vars(module))
    for node in ast.parse(inspect.getsource(module)).body:
        if isinstance(node, ast.If) and ast.unparse(node.test) in (
            "TYPE_CHECKING",
            "typing.TYPE_CHECKING",
        ):
            with warnings.catch_warnings():  # meshcat's pyzmq deprecation notice is not ours
                warnings.simplefilter("ignore", DeprecationWarning)
                exec(compile(ast.Module(node.body, []), module.__file__, "exec"), namespace)
    return namespace


@pytest.mark.parametrize("module_name", MODULES)
def test_annotations_name_real_types(module_name):
    """Every annotation of the public API evaluates to something (hints are never run else).

    With ``from __future__ import annotations`` a hint is a string: a misspelt name or a
    missing ``TYPE_CHECKING`` import would pass every other test.
    """
    namespace, bad = None, []
    for where, obj, _ in public_api(module_name):
        if obj is None or inspect.isclass(obj):
            continue
        for arg, hint in getattr(obj, "__annotations__", {}).items():
            if not isinstance(hint, str):
                continue
            if namespace is None:
                namespace = _hint_namespace(importlib.import_module(module_name))
            try:
                eval(hint, namespace)
            except Exception as exc:
                bad.append(f"{where}: {arg}: {hint!r}: {type(exc).__name__}: {exc}")
    assert not bad, "\n".join(bad)


def test_the_hint_check_reads_type_checking_imports():
    """``outputs`` names ``SimulationResult`` under ``TYPE_CHECKING`` only; the check finds it."""
    import rapm_pin.outputs as outputs

    assert "SimulationResult" not in vars(outputs)
    namespace = _hint_namespace(outputs)
    assert namespace["SimulationResult"].__module__ == "rapm_pin.simulation"
    with pytest.raises(NameError):
        eval("Mechanismm", namespace)


def test_known_gaps_name_checked_modules():
    assert set(KNOWN_GAPS) <= set(MODULES)


def test_every_module_but_the_kernels_is_checked():
    """``MODULES`` holds every ``.py`` file of the package outside ``rapm_pin/kernels``."""
    package = Path(rapm_pin.__file__).parent
    expected = set()
    for path in package.rglob("*.py"):
        parts = ("rapm_pin",) + path.relative_to(package).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        if not name.startswith("rapm_pin.kernels"):
            expected.add(name)
    assert set(MODULES) == expected
    assert "rapm_pin.solve" in MODULES and "rapm_pin.closed_loop.model" in MODULES


def test_public_exports_are_checked():
    """Each ``rp.*`` name is defined in a module of ``MODULES``."""
    for name in rapm_pin.__all__:
        assert getattr(rapm_pin, name).__module__ in MODULES, name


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

    def raising(x):
        """Refuse a negative ``x``.

        Args:
            x: a number.

        Raises:
            ValueError: ``x < 0``.
        """
        if x < 0:
            raise ValueError(f"x = {x} < 0")
        try:
            return None
        except KeyError as exc:
            raise exc  # a variable: where it was built documents it

    def raising_undocumented(x):
        """Refuse ``x``.

        Args:
            x: a number.

        Raises:
            ValueError: never; the section names another error.
        """
        if x:
            raise TypeError("no")
        raise ValueError("no")

    assert _problems(documented, "documented") == []
    assert _problems(undocumented, "u") == ["u: no Args section", "u: no Returns section"]
    assert _problems(no_result, "n") == []
    assert _raised(raising) == {"ValueError"}
    assert _problems(raising, "r") == []
    assert _problems(raising_undocumented, "r") == ["r: Raises section misses TypeError"]


def test_the_checker_flags_a_missing_annotation():
    def typed(x: float, *, scale: float = 2.0, **rest: object) -> float:
        return scale * x

    def untyped(x, y: int, *args, **rest):
        return x

    def untyped_result(x: float):
        return x

    assert _type_problems(typed, "t") == []
    assert _type_problems(untyped, "u") == ["u: untyped x, args, rest", "u: untyped result"]
    assert _type_problems(untyped_result, "r") == ["r: untyped result"]
