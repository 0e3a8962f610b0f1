"""The one error hierarchy of the studio: every user-facing failure is a StudioError."""

from __future__ import annotations

__all__ = ["DesignError", "ExportError", "SimError", "StudioError"]


class StudioError(Exception):
    """Root of every error the studio reports to a user (one line, no traceback)."""


class DesignError(StudioError, ValueError):
    """A design parameter or design file is invalid; the message names what and what is allowed."""


class ExportError(StudioError):
    """An export could not be written (bad format, bad output path)."""


class SimError(StudioError, ValueError):
    """A simulation, task, metric or policy request is invalid (unknown object or scale, bad
    force grid, a policy for another action mode); the message names what and what is allowed."""
