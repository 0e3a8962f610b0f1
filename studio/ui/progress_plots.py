"""The progress tab: best and median M, pool size and environment steps against the designs
a run has evaluated (uPlot, redrawn from each new snapshot)."""

from __future__ import annotations

import threading

import numpy as np
import viser
from viser import uplot

from studio.search.snapshot import RunSnapshot
from studio.ui.markup import md_escape

__all__ = ["COUNT_INCRS", "PLOT_PADDING", "ProgressPlots"]

_X = uplot.Series(label="designs evaluated")
COUNT_INCRS = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, 20000, 50000)
"""Tick spacings of an axis that counts designs: whole numbers only (uPlot's own choice puts
ticks at 0.5 designs when a run has a few)."""
PLOT_PADDING = (14, 24, 0, 0)
"""uPlot padding (top, right, bottom, left) [px]: room above the plot for half of the top
y-axis label, which viser's default top padding of 0 clips."""
_COUNT_X = uplot.Axis(incrs=COUNT_INCRS)
_COUNT_Y = uplot.Axis(incrs=COUNT_INCRS)
_AUTO_Y = uplot.Axis()


class ProgressPlots:
    """Three plots of the selected run (build it inside the tab's container)."""

    def __init__(self, client: viser.ClientHandle) -> None:
        self._lock = threading.Lock()
        gui = client.gui
        empty = (np.zeros(1), np.full(1, np.nan))
        self.summary = gui.add_markdown("No run selected.")
        x_scale = uplot.Scale(time=False, auto=True)
        self.auc = gui.add_uplot(
            data=(*empty, np.full(1, np.nan)),
            series=(_X, uplot.Series(label="best M [%]", stroke="#3c6eb4", width=2),
                    uplot.Series(label="median M of the pool [%]", stroke="#d9822b",
                                 width=2)),
            scales={"x": x_scale, "y": uplot.Scale(auto=True)},
            axes=(_COUNT_X, _AUTO_Y), padding=PLOT_PADDING,
            title="M (AUC of S(F)) vs designs evaluated", aspect=1.6)
        self.pool = gui.add_uplot(
            data=empty,
            series=(_X, uplot.Series(label="pool size", stroke="#3a9a5b", width=2)),
            scales={"x": x_scale, "y": uplot.Scale(auto=True)},
            axes=(_COUNT_X, _COUNT_Y), padding=PLOT_PADDING,
            title="elite pool size", aspect=2.2)
        self.steps = gui.add_uplot(
            data=empty,
            series=(_X, uplot.Series(label="env steps [M]", stroke="#7a5cb0", width=2)),
            scales={"x": x_scale, "y": uplot.Scale(auto=True)},
            axes=(_COUNT_X, _AUTO_Y), padding=PLOT_PADDING,
            title="environment steps spent fine-tuning", aspect=2.2)
        self.points = 0
        """Points on the plots now (tests read it)."""

    def show(self, snap: RunSnapshot | None) -> None:
        with self._lock:
            if snap is None:
                self.summary.content = "No run selected."
                return
            p = snap.progress
            n = len(p.evaluated)
            self.points = n
            best = "-" if snap.best_auc is None else f"{snap.best_auc:.1f} %"
            self.summary.content = (
                f"Run **{md_escape(snap.name)}** ({snap.status}): {snap.designs_evaluated} designs "
                f"evaluated, pool {snap.pool_size}, best M {best}, "
                f"{snap.env_steps / 1e6:.2f} M env steps.")
            if n == 0:
                return
            self.auc.data = (p.evaluated, p.best, p.median)
            self.pool.data = (p.evaluated, p.pool)
            self.steps.data = (p.evaluated, p.env_steps / 1e6)
