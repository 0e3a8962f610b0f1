"""Every name a package's __all__ exports exists (docs/architecture.md)."""

from __future__ import annotations

import importlib
import pkgutil

import studio


def test_all_names_exist():
    checked = 0
    for info in pkgutil.walk_packages(studio.__path__, "studio."):
        if info.name.startswith(("studio.ui", "studio.commands")):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", []):
            assert hasattr(module, name), f"{info.name}.__all__ lists missing {name!r}"
            checked += 1
    assert checked > 20
