"""The one error hierarchy of the studio: every user-facing failure is a StudioError."""

from __future__ import annotations

__all__ = ["DesignError", "ExportError", "InfeasibleDesignError", "SearchError", "SimError",
           "StudioError", "WriteError"]


class StudioError(Exception):
    """Root of every error the studio reports to a user (one line, no traceback)."""


class DesignError(StudioError, ValueError):
    """A design parameter or design file is invalid; the message names what and what is allowed."""


class InfeasibleDesignError(DesignError):
    """A design whose fingers overlap each other (studio.geometry.interference); the message
    names the two fingers, the pose and the shared volume."""


class ExportError(StudioError):
    """An export could not be written (bad format, bad output path)."""


class SimError(StudioError, ValueError):
    """A simulation, task, metric or policy request is invalid (unknown object or scale, bad
    force grid, a policy for another action mode); the message names what and what is allowed."""


class SearchError(StudioError, ValueError):
    """A co-design search request, config, run store or run folder is invalid (bad config key
    or value, a run folder that is missing or already running, a policy file that is missing or
    does not match its recorded hash); the message names what and what is allowed."""


class WriteError(StudioError, OSError):
    """A file or folder could not be written (full disk, no permission, a folder or a file in
    the way); the write was atomic, so nothing half-written is left under its name. It is an
    OSError too (with the `errno` of the cause), for callers that catch those."""
