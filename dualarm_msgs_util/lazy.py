"""Package namespaces whose public names are imported on first use (PEP 562). No rclpy.

A package's ``__init__`` that imports every part of the package makes each process pay for all
of them: the graph's collector and recorder need none of the compiled kernels, yet importing them
costs numba and, through numba, scipy (about 0.4 s of CPU in every such process, at every graph
start). With :func:`lazy_exports` a name is imported from its module when it is first asked for,
then kept in the package's namespace; ``from pkg import name``, ``pkg.name`` and ``pkg.submodule``
work as before.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from typing import Callable, Mapping, Sequence

__all__ = ["lazy_exports", "lazy_module"]


def lazy_exports(
    package: str, exports: Mapping[str, Sequence[str]]
) -> tuple[list[str], Callable[[str], object], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` for the ``__init__`` of ``package``.

    ``exports`` maps a submodule (``".kinematics"``) to the public names it defines, in the order
    of ``__all__``. Any other attribute that names a submodule imports it, as an eager
    ``__init__`` would have; anything else is an AttributeError.
    """
    where = {name: mod for mod, names in exports.items() for name in names}

    def __getattr__(name: str) -> object:
        pkg = sys.modules[package]
        if name in where:
            value = getattr(importlib.import_module(where[name], package), name)
        elif not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}"):
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(pkg, name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(sys.modules[package].__dict__) | set(where))

    class _Package(types.ModuleType):
        def __setattr__(self, name: str, value: object) -> None:
            # Importing a submodule binds its name in the package; where an export has that name
            # (dualarm_engine.simulate, the function of dualarm_engine/simulate.py), the export
            # keeps it, as the eager ``from .simulate import simulate`` made it.
            if (
                name in where
                and isinstance(value, types.ModuleType)
                and value.__name__ == f"{package}.{name}"
            ):
                return
            super().__setattr__(name, value)

    sys.modules[package].__class__ = _Package
    return list(where), __getattr__, __dir__


class lazy_module:  # noqa: N801 - stands in for a module name
    """A module-level name bound to a module that is imported on first attribute access.

    ``kernels = lazy_module("pkg.kernels", globals(), "kernels")`` in place of
    ``from . import kernels``: the first ``kernels.f`` imports the module and rebinds the global
    name to it, so later calls cost what a plain module global costs (the per-step paths of the
    nodes call kernels)."""

    def __init__(self, name: str, namespace: dict, as_name: str):
        self._name, self._namespace, self._as = name, namespace, as_name

    def __getattr__(self, attr: str):
        module = importlib.import_module(self._name)
        self._namespace[self._as] = module
        return getattr(module, attr)
