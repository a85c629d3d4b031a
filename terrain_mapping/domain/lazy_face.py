"""The public face of a package, imported on first use (PEP 562), so that naming a package costs nothing.

A package's ``__init__`` lists what it offers once, as imports under ``if TYPE_CHECKING:`` (so type
checkers and readers see the names and where they live), and ends with::

    __all__, __getattr__ = lazy_face(__name__, __file__)

which reads that block from the source and imports a name when it is first read
(``terrain_mapping.run.load_scenario``), not when the package is: ``terrain-mapping --help`` imports
``terrain_mapping.run.progress`` and must not pay for the closed loop.
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["face_exports", "lazy_face"]


def face_exports(source: str) -> dict[str, str]:
    """Name → module (absolute) of every ``from MODULE import NAME [as NAME]`` under ``if TYPE_CHECKING:``."""
    exports: dict[str, str] = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom) and stmt.module and not stmt.level:
                    exports.update({alias.asname or alias.name: stmt.module for alias in stmt.names})
    return exports


def lazy_face(package: str, init_file: str) -> tuple[list[str], Callable[[str], object]]:
    """``(__all__, __getattr__)`` for ``package``, whose ``__init__`` is ``init_file``.

    The ``__getattr__`` imports a listed name's module on the first read of the name, binds the name in
    the package (the next read is a plain attribute) and raises :class:`AttributeError` for any other.
    """
    table = face_exports(Path(init_file).read_text(encoding="utf-8"))

    def __getattr__(name: str) -> object:
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    return sorted(table), __getattr__
