"""DASH Studio: design, simulate, search and print DASH soft robotic hands."""

from __future__ import annotations

from studio.design import PARAMETERS, PRESETS, HandDesign, load_design, save_design
from studio.errors import DesignError, ExportError, StudioError

__all__ = [
    "PARAMETERS",
    "PRESETS",
    "DesignError",
    "ExportError",
    "HandDesign",
    "StudioError",
    "load_design",
    "save_design",
]

__version__ = "0.1.0"
