"""The compare tab: two elites of a run side by side (parameter differences, both S(F)
curves), and both played at once under the same force."""

from __future__ import annotations

import re
import threading

import numpy as np
import viser
from viser import uplot

from studio.design import PARAMETERS
from studio.errors import StudioError
from studio.model.objects import INSTANCES
from studio.search.snapshot import Elite, RunSnapshot
from studio.search.store import RunStore
from studio.task.auc import difference_verdict
from studio.task.definition import FORCE_LEVELS, FORCE_MAX_N
from studio.ui.actions import guarded
from studio.ui.compare_play import ComparePlayer, Side
from studio.ui.markup import md_escape
from studio.ui.physics_view import instance_label

__all__ = ["Compare", "parameter_differences"]

_NONE = "(none)"
_FORCES = np.linspace(0.0, FORCE_MAX_N, FORCE_LEVELS)  # the metric's grid; a run's own below
_SPEC = {p.name: p for p in PARAMETERS}


def parameter_differences(a: Elite, b: Elite) -> tuple[str, str]:
    """Markdown: (M of both, how many parameters differ and, where both are validated, their
    validated M and paired difference; a table of those parameters, the largest difference
    relative to the parameter's range first)."""
    rows = []
    for name, spec in _SPEC.items():
        va, vb = a.parameters[name], b.parameters[name]
        if spec.choices:
            if va != vb:
                rows.append((1.0, f"| {name} | {va} | {vb} | |"))
            continue
        d = float(vb) - float(va)
        if abs(d) > 1e-9:
            span = float(spec.max or 1.0) - float(spec.min or 0.0)
            rows.append((abs(d) / span, f"| {name} [{spec.unit}] | {float(va):.1f} | "
                                        f"{float(vb):.1f} | {d:+.1f} |"))
    ma = "unscored" if a.score is None else f"{a.score:.1f} %"
    mb = "unscored" if b.score is None else f"{b.score:.1f} %"
    head = (f"**A** design {a.id} {md_escape(a.name, code=True)} M {ma} · **B** design {b.id} "
            f"{md_escape(b.name, code=True)} M {mb}; "
            f"{len(rows)} of {len(_SPEC)} parameters differ (table below).")
    pair = b.validated_vs(a)
    if pair is not None and a.validated_auc is not None and b.validated_auc is not None:
        d, se = pair
        se_text = f" ± {se:.1f}" if np.isfinite(se) else ""
        head += (f" Validated on held-out episodes (seed {a.validated_seed}): A "
                 f"{a.validated_auc:.1f} %, B {b.validated_auc:.1f} %, B − A paired "
                 f"{d:+.1f}{se_text}: {difference_verdict(d, se)}.")
    if not rows:
        return head, ""
    table = ["| parameter | A | B | B − A |", "|---|---|---|---|"]
    table += [r for _, r in sorted(rows, key=lambda r: -r[0])]
    return head, "\n".join(table)


class Compare:
    """The compare tab of one browser tab (build it inside the tab's container)."""

    def __init__(self, client: viser.ClientHandle, physics: bool = True) -> None:
        self._client = client
        self._lock = threading.RLock()
        self._snap: RunSnapshot | None = None
        self._curves: dict[tuple[str, int], list[dict[str, float]]] = {}
        gui = client.gui
        self.header = gui.add_markdown("Pick designs A and B here or with the A / B buttons "
                                       "of the gallery.")
        self.a = gui.add_dropdown("design A", (_NONE,), initial_value=_NONE)
        self.b = gui.add_dropdown("design B", (_NONE,), initial_value=_NONE)
        self.summary = gui.add_markdown("")
        self.plot = gui.add_uplot(
            data=(_FORCES, np.full(_FORCES.size, np.nan), np.full(_FORCES.size, np.nan)),
            series=(uplot.Series(label="F [N]"),
                    uplot.Series(label="A", stroke="#3c6eb4", width=2),
                    uplot.Series(label="B", stroke="#d9822b", width=2, dash=(6.0, 4.0))),
            scales={"x": uplot.Scale(time=False, range=(0.0, FORCE_MAX_N)),
                    "y": uplot.Scale(range=(0.0, 1.0))},
            title="S(F): success rate vs external force", aspect=1.5)
        self.player: ComparePlayer | None = None
        if physics:
            labels = [instance_label(i) for i in INSTANCES]
            self.instance = gui.add_dropdown("play object", labels, initial_value="board x1")
            self.force = gui.add_slider("same force [N]", 0.0, FORCE_MAX_N, 0.5, 0.0,
                                        hint="external force on the object of both hands")
            self.play = gui.add_button("play A and B together", icon=viser.Icon.PLAYER_PLAY)
            self.play_result = gui.add_markdown("")
            self.player = ComparePlayer(client, self._played)
            toggle = guarded(client, "Cannot play", self._toggle, self.play_result)
            self.play.on_click(lambda _: threading.Thread(
                target=toggle, name="compare-start", daemon=True).start())
        self.diff = gui.add_markdown("")
        update = guarded(client, "Compare not updated", lambda _: self._update(), self.summary)
        self.a.on_update(update)
        self.b.on_update(update)

    # ---- selection ------------------------------------------------------------------------
    def show(self, snap: RunSnapshot | None) -> None:
        """Offer `snap`'s elites; keep the picks still in it (the best two at first)."""
        with self._lock:
            self._snap = snap
            elites = () if snap is None else snap.elites
            wanted = [self._id(self.a.value), self._id(self.b.value)]
            if wanted == [None, None] and len(elites) >= 2:
                wanted = [elites[0].id, elites[1].id]
            labels = (_NONE, *(_label(r, e) for r, e in enumerate(elites, start=1)))
            for menu, want in zip((self.a, self.b), wanted, strict=True):
                if tuple(menu.options) != labels:
                    menu.options = labels
                keep = next((_label(r, e) for r, e in enumerate(elites, start=1)
                             if e.id == want), _NONE)
                if menu.value != keep:
                    menu.value = keep  # type: ignore[misc]  # viser types it read-only
            self._update()

    def pick(self, side: str, elite: Elite) -> None:
        """Make `elite` design A or B."""
        with self._lock:
            menu = self.a if side == "A" else self.b
            label = next((o for o in menu.options if self._id(o) == elite.id), None)
            if label is None:
                return
            menu.value = label  # type: ignore[misc]
        self._update()

    def picked(self) -> tuple[Elite | None, Elite | None]:
        with self._lock:
            snap = self._snap
            if snap is None:
                return None, None
            return (snap.elite(self._id(self.a.value) or -1),
                    snap.elite(self._id(self.b.value) or -1))

    @staticmethod
    def _id(label: str) -> int | None:
        found = re.match(r"rank \d+ · design (\d+) ", label)
        return None if found is None else int(found.group(1))

    def _update(self) -> None:
        with self._lock:
            snap = self._snap
            a, b = self.picked()
            if snap is None or a is None or b is None:
                self.summary.content = "Pick two designs of the run to compare."
                self.diff.content = ""
                self.plot.data = (_FORCES, np.full(_FORCES.size, np.nan),
                                  np.full(_FORCES.size, np.nan))
                return
            head, table = parameter_differences(a, b)
            try:
                curves = [self._curve(snap, e) for e in (a, b)]
            except StudioError as exc:
                curves = [[], []]
                head += f"\n\n**Cannot read the curves:** {exc}"
            if self.summary.content != head:
                self.summary.content = head
            if self.diff.content != table:
                self.diff.content = table
            grid = _grid(curves)
            self.plot.data = (grid, *(_on_grid(c, grid) for c in curves))

    def _curve(self, snap: RunSnapshot, elite: Elite) -> list[dict[str, float]]:
        key = (str(snap.run_dir), elite.id)
        curve = self._curves.get(key)
        if curve is None:
            with RunStore.open(snap.run_dir, readonly=True) as store:
                curve = store.curve(elite.id)
            if curve:  # a scored design's curve never changes
                self._curves[key] = curve
        return curve

    # ---- playing --------------------------------------------------------------------------
    def _toggle(self) -> None:
        assert self.player is not None
        if self.player.playing:
            self.player.stop()
            self.player.restore_camera()
            self.play.label = "play A and B together"
            self.play.icon = viser.Icon.PLAYER_PLAY
            return
        with self._lock:
            snap = self._snap
            a, b = self.picked()
        if snap is None or a is None or b is None:
            self.play_result.content = "**Cannot play:** pick designs A and B first."
            return
        sides = []
        for label, e in (("A", a), ("B", b)):
            sides.append(Side(label, e.label, e.design(snap.name),
                              str(snap.run_dir / e.policy)))
        instance = next(i for i in INSTANCES if instance_label(i) == self.instance.value)
        self.play.disabled = True
        self.play_result.content = "Building both scenes..."
        try:
            self.player.start(sides, instance, float(self.force.value))
        except StudioError as exc:
            self.play_result.content = f"**Cannot play:** {md_escape(exc)}"
            return
        finally:
            self.play.disabled = False
        self.player.look()
        self.play.label = "stop playing"
        self.play.icon = viser.Icon.PLAYER_STOP
        self.play_result.content = (f"Playing A and B on **{self.instance.value}** at "
                                    f"{float(self.force.value):.2f} N (camera moved to them).")

    def _played(self, text: str) -> None:
        self.play_result.content = text

    def close(self) -> None:
        if self.player is not None:
            self.player.close()


def _grid(curves: list[list[dict[str, float]]]) -> np.ndarray:
    """The force levels to plot [N]: those of the first curve that has points (a run's own
    grid: 0-1 N in an old run), else the metric's."""
    for curve in curves:
        if curve:
            return np.array([float(p["force"]) for p in curve])
    return _FORCES


def _on_grid(curve: list[dict[str, float]], grid: np.ndarray = _FORCES) -> np.ndarray:
    """S at the force levels of `grid` (NaN where the curve has no point there)."""
    out = np.full(grid.size, np.nan)
    for point in curve:
        hit = np.flatnonzero(np.isclose(grid, float(point["force"]), atol=1e-9))
        if hit.size:
            out[hit[0]] = float(point["success"])
    return out


def _label(rank: int, elite: Elite) -> str:
    """A design in the A / B menus: `rank 1 · design 26 c17s1 (M 88.3 % confirmed)`."""
    return f"rank {rank} · {elite.label}"
