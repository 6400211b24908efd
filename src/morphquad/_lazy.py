"""Lazy package exports (PEP 562): a package's public names load their module on first use, so
importing a package never drags in numba kernels or plotting it does not need."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def attach(package: str, exports: dict[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package`` exporting ``name -> module`` lazily."""

    def __getattr__(name: str) -> Any:
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        return getattr(importlib.import_module(module), name)

    names = sorted(exports)

    def __dir__() -> list[str]:
        return list(names)

    return __getattr__, __dir__, list(names)
