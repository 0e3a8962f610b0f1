"""Frame the hand: point a tab's camera so the CAD and the physics preview fill the part of the
canvas the control panel leaves free, at whatever size the canvas has.

The view direction stays the default one (`studio.ui.layout`); the camera moves along it
until every corner of the two bounding boxes projects inside the free part with a margin,
and sideways so that they sit in its middle. A tab frames the hand on load, on a preset
change and on its "frame the hand" button, and again when its canvas changes size (the runs
window opening beside it) until the user moves the camera.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np
import viser

from studio.ui.layout import CAMERA_FOV, CAMERA_LOOK_AT, CAMERA_POSITION

__all__ = ["ECHO_S", "PANEL_PX", "HandFramer", "box_corners",
           "frame_points"]

PANEL_PX = 24 * 16 + 32
"""Canvas width the control panel covers on the right [px]: viser's large control width
(24 em of 16 px) and its margins."""
ECHO_S = 2.0
"""Camera reports within this long after a framing are the tab animating toward it, not the
user moving the camera [s] (viser's client eases the camera to a new pose and reports the
poses on the way)."""
_MIN_FREE_PX = 100
"""Narrowest free part the hand is framed in [px] (narrower: the whole canvas)."""
_MARGIN = 0.06
"""Free fraction of the free part kept around the hand on each side."""


def box_corners(points: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of the axis-aligned bounding box of `points` (N, 3)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


def _basis(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    fwd = direction / np.linalg.norm(direction)
    right = np.cross(fwd, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    return fwd, right, np.cross(right, fwd)


def frame_points(points: np.ndarray, width: int, height: int, *, fov: float = CAMERA_FOV,
                 covered_right: float = PANEL_PX,
                 direction: tuple[float, float, float] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) [m] of a camera looking along `direction` (default: the default
    view's) with vertical field of view `fov` [rad], in a `width` x `height` canvas whose
    right `covered_right` px are covered, that shows every one of `points` (N, 3) in the
    uncovered part with a margin, centred in it."""
    d = np.asarray(direction if direction is not None
                   else np.subtract(CAMERA_LOOK_AT, CAMERA_POSITION), dtype=float)
    fwd, right, up = _basis(d)
    free_w = width - covered_right if width - covered_right >= _MIN_FREE_PX else width
    f = 0.5 * height / math.tan(0.5 * fov)
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    rel = points - centre
    x, y, z = rel @ right, rel @ up, rel @ fwd  # (N,) each
    half_w, half_h = 0.5 * free_w * (1 - 2 * _MARGIN), 0.5 * height * (1 - 2 * _MARGIN)
    c = 0.5 * free_w - 0.5 * width  # the free part's middle, from the canvas's [px]
    # A camera at distance D behind the centre and `shift` to its right sees a point at
    # u = f (x - shift) / (D + z) px from the canvas's middle; it must lie in c +- half_w:
    # shift >= x - (c + half_w)(D + z)/f and shift <= x - (c - half_w)(D + z)/f. The
    # smallest D where such a shift exists (and |y| f / (D + z) <= half_h), by bisection.

    def shifts(dist: float) -> tuple[float, float]:
        depth = dist + z
        return (float(np.max(x - (c + half_w) * depth / f)),
                float(np.min(x - (c - half_w) * depth / f)))

    def fits(dist: float) -> bool:
        lo, hi = shifts(dist)
        return (float(z.min()) + dist > 1e-3 and lo <= hi
                and bool(np.all(np.abs(y) * f <= half_h * (dist + z))))

    near, far = 0.0, 1.0
    while not fits(far):
        near, far = far, 2.0 * far
    for _ in range(50):
        mid = 0.5 * (near + far)
        near, far = (near, mid) if fits(mid) else (mid, far)
    dist = far
    lo, hi = shifts(dist)
    look_at = centre + 0.5 * (lo + hi) * right
    return look_at - dist * fwd, look_at


class HandFramer:
    """Frames one tab's hand (`points()`: the scene points to show, None before a build)."""

    def __init__(self, client: viser.ClientHandle,
                 points: Callable[[], np.ndarray | None],
                 kinds: tuple[str, ...] = ("cad", "physics")) -> None:
        self._client = client
        self._points = points
        self._lock = threading.Lock()
        self.auto = True
        """Frame again on a canvas resize (until the user moves the camera)."""
        self._kinds = tuple(kinds)
        self._pending = set(self._kinds)
        """The builds (`kinds`: the CAD's, the preview's) still to frame the hand after the
        load, a preset change or the button: the next build of each frames it once; later
        ones (a slider's rebuild, a by-hand episode's preview) do not move the camera."""
        self._set: tuple[np.ndarray, tuple[int, int]] | None = None
        """The position last set and the canvas size it was framed for."""
        self._recent: list[np.ndarray] = []
        """The positions set lately: the tab echoes each, perhaps after a newer one is set."""
        self.framed = 0
        """How many times the camera was framed (tests read it)."""
        self._set_at = 0.0  # when the camera was last framed (time.monotonic)
        client.camera.on_update(self._camera_moved)

    def request(self) -> None:
        """Frame now and after the builds to come (load, preset change, the button)."""
        with self._lock:
            self.auto = True
            self._pending = set(self._kinds)
        self.frame()

    def built(self, kind: str) -> None:
        """A build of `kind` finished: frame the new hand if it is the first of its kind since
        the load, a preset change or the button, and the user has not moved the camera."""
        with self._lock:
            due = self.auto and kind in self._pending
            self._pending.discard(kind)
        if due:
            self.frame()

    def _size(self) -> tuple[int, int]:
        """The canvas size the tab last reported ((0, 0): none yet)."""
        cam = self._client.camera
        if cam.update_timestamp == 0.0:
            return 0, 0
        return int(cam.image_width), int(cam.image_height)

    def frame(self) -> None:
        points = self._points()
        if points is None or len(points) == 0:
            return
        size = self._size()
        position, look_at = frame_points(points, *(size if size[0] else (1400, 900)),
                                         fov=CAMERA_FOV)  # (before the first report: a guess)
        with self._lock:
            self._set = (position, size)
            self._recent = [*self._recent[-7:], position]
            self._set_at = time.monotonic()
            self.framed += 1
        cam = self._client.camera
        with self._client.atomic():
            cam.fov = CAMERA_FOV
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = tuple(position)
            cam.look_at = tuple(look_at)

    def _camera_moved(self, camera: viser.CameraHandle) -> None:
        """The tab's camera changed: by our own framing, by a new canvas size or the tab's
        first report of it (frame again while auto), or by the user (auto stops)."""
        with self._lock:
            last, recent, since = self._set, list(self._recent), time.monotonic() - self._set_at
        if last is None:
            return
        _, size = last
        at = np.asarray(camera.position)
        moved = since > ECHO_S and all(float(np.linalg.norm(at - p)) > 2e-3 for p in recent)
        resized = (int(camera.image_width), int(camera.image_height)) != size
        if moved and not resized:
            with self._lock:
                self.auto = False
        elif resized and self.auto:
            self.frame()
