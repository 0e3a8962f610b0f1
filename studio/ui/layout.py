"""The default view of a tab: the control panel's top-level order (one table) and the camera.

viser sorts the elements of a container by `order`; an element created without one gets the
next value of a counter that all tabs of the server share, so a folder numbered by the
counter falls below the folders with fixed values once enough tabs have connected. Every
top-level element of the control panel therefore takes its `order` from `TOP_LEVEL`, and
every tab shows the same order however many came before. (Inside a folder the counter is
fine: a tab creates a folder's children one after another.)
"""

from __future__ import annotations

from typing import Any

__all__ = ["CAMERA_FOV", "CAMERA_LOOK_AT", "CAMERA_POSITION", "TOP_LEVEL", "frame_default_view",
           "panel_order"]

TOP_LEVEL: tuple[str, ...] = (
    "Design", "Palm", "Index placement", "Middle placement", "Ring placement",
    "Thumb placement", "Phalanges", "Finger section", "Design file",
    "Export",
    "Physics preview", "Joints [deg]", "Play policy", "Try by hand", "Evaluate (AUC of S(F))",
    "Print report",
)
"""The control panel's top-level elements, top to bottom (folder titles; viser's title bar
names the studio, so the panel has no heading of its own)."""

CAMERA_POSITION = (0.533, -0.113, 0.37)
"""Where a new tab's camera sits [m]."""
CAMERA_LOOK_AT = (0.18, 0.24, 0.02)
"""What it looks at [m]: between the CAD at the origin and the physics preview beside it."""
CAMERA_FOV = 0.8727
"""Its vertical field of view [rad] (50 degrees). With the runs window collapsed, the CAD
and the preview both lie left of the control panel in a 1500 x 950 window."""


def panel_order(name: str) -> float:
    """The `order` of the top-level element `name` (an entry of `TOP_LEVEL`)."""
    try:
        return float(TOP_LEVEL.index(name) + 1)
    except ValueError:
        raise KeyError(f"{name!r} has no place in the control panel; add it to "
                       f"studio.ui.layout.TOP_LEVEL ({', '.join(TOP_LEVEL)})") from None


def frame_default_view(client: Any) -> None:
    """Point a new tab's camera (a `viser.ClientHandle`) at the CAD and the preview."""
    client.camera.fov = CAMERA_FOV
    client.camera.position = CAMERA_POSITION
    client.camera.look_at = CAMERA_LOOK_AT
