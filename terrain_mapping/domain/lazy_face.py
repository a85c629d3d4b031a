"""The public face of a package, imported on first use (PEP 562), so that naming a package costs nothing.

A package's ``__init__`` lists what it offers and which of its modules holds each name; a name is imported
when first read (``terrain_mapping.run.load_scenario``), not when the package is (``terrain-mapping --help``
imports ``terrain_mapping.run.progress`` and must not pay for the closed loop). Type checkers read the same
names from an ``if TYPE_CHECKING:`` block beside the call.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping

__all__ = ["lazy_face"]


def lazy_face(package: str, exports: Mapping[str, str]) -> tuple[list[str], Callable[[str], object]]:
    """``(__all__, __getattr__)`` for ``package`` whose public names are ``exports``: name → module of the
    package (``{"Scenario": "scenario"}``: ``package.scenario.Scenario``).

    The ``__getattr__`` imports the module on the first read of a name, binds the name in the package (the
    next read is a plain attribute) and raises :class:`AttributeError` for any other name.
    """
    table = dict(exports)

    def __getattr__(name: str) -> object:
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)
        return value

    return sorted(table), __getattr__
