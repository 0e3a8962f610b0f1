"""The browser studio (viser): editor, live CAD, physics preview, export."""

from __future__ import annotations

from studio.ui.app import Session, Studio, serve

__all__ = ["Session", "Studio", "serve"]
