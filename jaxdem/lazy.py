"""Package namespaces resolved on first use (PEP 562), so that importing a package stays light
and its modules import each other freely."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence


def exports(package: str, modules: Sequence[str], where: Mapping[str, str]
            ) -> tuple[Callable[[str], object], list[str]]:
    """``(__getattr__, __all__)`` for ``package``: its ``modules`` by name and each public name
    of ``where`` from the module (relative to ``package``) that defines it."""

    def __getattr__(name: str):
        if name in modules:
            return importlib.import_module(f".{name}", package)
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f".{where[name]}", package), name)

    return __getattr__, [*modules, *sorted(where)]
