"""Lazy re-exports for packages (PEP 562): a name is imported from its module on first access,
so importing a package stays cheap (no PyBullet, trimesh or SciPy until they are used)."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, where: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` whose names ``where[name]`` (a submodule,
    relative to the package) provides; assign them at the package's module level."""

    def getattr_(name: str) -> Any:
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{where[name]}", package), name)
        sys.modules[package].__dict__[name] = value  # later lookups skip this function
        return value

    def dir_() -> list[str]:
        return sorted([*sys.modules[package].__dict__, *where])

    return getattr_, dir_
