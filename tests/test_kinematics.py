"""The ``kinematics`` package as a whole: its import boundary (per-module tests beside it)."""

import ast
from pathlib import Path

import rapm_pin.kinematics

PACKAGE = Path(rapm_pin.kinematics.__file__).parent


def _runtime_imports(tree: ast.Module):
    """Modules imported outside ``if TYPE_CHECKING:`` blocks, as ``(level, module, names)``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            node.body = []  # skip the type-only imports
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            yield node.level, node.module or "", [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield 0, a.name, []


def test_kinematics_imports_mechanism_for_types_only():
    """Kinematics needs ``Mechanism`` for its type hints only: it never imports ``mechanism``.

    (``mechanism``, the parameters, uses no other layer; ``tests/test_imports.py`` checks that
    direction and the whole graph.)
    """
    for path in sorted(PACKAGE.glob("*.py")):
        for level, module, names in _runtime_imports(ast.parse(path.read_text())):
            absolute = module if level == 0 else "rapm_pin." * (level == 2) + module
            assert "mechanism" not in absolute.split("."), (path.name, module)
            if level == 2 and not module:
                assert "mechanism" not in names, (path.name, names)
