"""The gallery tab: a run's elite pool ranked by M, one card per design, updated in place.

Ranked by the confirmed M where there is one, else the screened M (docs/search.md); each
card shows M +- SE marked `confirmed` or `screened`, and where the finished run validated it,
its validated M on held-out episodes with the paired difference to the best validated seed
(a gain only beyond 2 SE).

A card is a thumbnail, M with the per-object scores and the lineage, and one row of
buttons: load into the editor, set as design A or B of the comparison, export. The tab keeps
a fixed set of cards and rewrites only those whose design or text changed, so a run with
hundreds of elites costs one snapshot read and at most `shown` small updates per commit.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

from studio.search.changes import seed_changes
from studio.search.pool import current_metric_version
from studio.search.snapshot import Elite, RunSnapshot
from studio.task.auc import difference_verdict
from studio.ui.actions import guarded
from studio.ui.markup import md_escape
from studio.ui.thumbnails import THUMB_SIZE, thumb_key

__all__ = ["ACTIONS", "SHOW_TOP", "Gallery", "card_key", "elite_markdown", "score_mark", "seed_of",
           "validation_text"]

SHOW_TOP = ("6", "12", "24")
"""How many of the best elites the gallery shows."""
ACTIONS = ("load", "A", "B", "STL", "3MF", "MJCF")
"""A card's buttons: load into the editor, compare as A / B, export (STL zip, 3MF, MJCF zip)."""
EXPORT_KINDS = {"STL": "stl", "3MF": "3mf", "MJCF": "mjcf"}
_PLACEHOLDER = np.full((THUMB_SIZE[1], THUMB_SIZE[0], 3), 232, dtype=np.uint8)


def score_mark(elite: Elite) -> str:
    """`± SE confirmed` or `± SE screened` after M (no ± where the SE is unknown)."""
    se = "" if elite.score_se is None else f"± {elite.score_se:.1f} "
    return se + ("confirmed" if elite.confirmed else "screened")


def validation_text(elite: Elite, reference: Elite | None) -> str:
    """`validated M 84.3 ± 1.3 % on held-out episodes (seed 1) · vs v5 −1.0 ± 1.3: inside
    the noise` (empty when `elite` is not validated)."""
    if not elite.validated or elite.validated_auc is None:
        return ""
    se = "" if elite.validated_auc_se is None else f" ± {elite.validated_auc_se:.1f}"
    text = (f"**validated M {elite.validated_auc:.1f}{se} %** on held-out episodes (seed "
            f"{elite.validated_seed})")
    pair = None if reference is None or reference.id == elite.id else \
        elite.validated_vs(reference)
    if pair is not None and reference is not None:
        d, dse = pair
        verdict = difference_verdict(d, dse)
        dse_text = f" ± {dse:.1f}" if np.isfinite(dse) else ""
        text += (f" · vs seed {md_escape(reference.name, code=True)} "
                 f"{d:+.1f}{dse_text}: {verdict}")
    return text


def seed_of(elite: Elite, snap: RunSnapshot) -> Elite | None:
    """The seed design `elite` descends from (the root of its lineage; None for a seed)."""
    if elite.kind == "seed" or not elite.lineage:
        return None
    return snap.elite(elite.lineage[0])


def card_key(elite: Elite, snap: RunSnapshot) -> str:
    """The key of a card's thumbnail: the design with its seed's outline (a seed: alone)."""
    seed = seed_of(elite, snap)
    return thumb_key(elite.parameters, None if seed is None else seed.parameters)


def elite_markdown(rank: int, elite: Elite, names: dict[int, str],
                   reference: Elite | None = None, seed: Elite | None = None) -> str:
    """A card's text: rank, M ± SE (confirmed or screened), S(0), per-object M, lineage
    (source and stones); S(0) and per-object M are the confirmation's where there is one;
    the validated M and its paired difference to `reference` (`validation_text`); what it
    changed from `seed` (its three largest changes and the fingertip, `seed_changes`)."""
    m = "not scored yet" if elite.score is None else f"M {elite.score:.1f} %"
    mark = "" if elite.score is None else f" {score_mark(elite)}"
    head = f"**rank {rank} · {m}**{mark} · design {elite.id} {md_escape(elite.name, code=True)}"
    s0 = elite.confirmed_success_at_zero if elite.confirmed else elite.success_at_zero
    if s0 is not None:
        head += f" · S(0) {s0:.2f}"
    per_object = elite.confirmed_per_object if elite.confirmed else elite.per_object
    objects = " · ".join(f"{k} {v:.0f}" for k, v in
                         sorted(per_object.items(), key=lambda kv: -kv[1]))
    if elite.kind == "seed":
        origin = "seed design of the run"
    else:
        source = "" if elite.source_id is None else (
            f"from design {elite.source_id} "
            f"{md_escape(names.get(elite.source_id, '?'), code=True)}, ")
        stones = f"{elite.stone} stone{'s' if elite.stone != 1 else ''}"
        tuned = f"fine-tuned {elite.env_steps / 1e3:.1f}k steps" if elite.fine_tuned else \
            "source's policy passed"
        chain = "designs " + " → ".join(str(i) for i in (*elite.lineage, elite.id))
        cand = "" if elite.candidate_id is None else f" of candidate {elite.candidate_id}"
        origin = f"{source}{stones}{cand} ({tuned}); {chain}"
    confirmation = "" if not elite.confirmed or elite.auc is None else (
        f"confirmed at {elite.confirmed_goals} goals; screened M {elite.auc:.1f} %")
    changed = "" if seed is None else md_escape(
        seed_changes(elite.parameters, seed.parameters, seed.name).describe())
    changed = f"**changed** {changed}" if changed else ""
    lines = [head, changed, validation_text(elite, reference),
             f"per object M [%]: {objects}" if objects else "", confirmation, origin]
    return "\n\n".join(line for line in lines if line)


@dataclass
class _Card:
    image: viser.GuiImageHandle
    text: viser.GuiMarkdownHandle
    actions: viser.GuiButtonGroupHandle
    elite: Elite | None = None
    thumb: str | None = None
    """Thumbnail key on show (None: the placeholder)."""
    content: str = ""


class Gallery:
    """The gallery tab of one browser tab (build it inside the tab's container)."""

    def __init__(self, client: viser.ClientHandle,
                 thumbnail: Callable[[RunSnapshot, Elite], np.ndarray | None],
                 on_action: Callable[[str, RunSnapshot, Elite], None]) -> None:
        self._client = client
        self._thumbnail = thumbnail
        self._on_action = on_action
        self._lock = threading.RLock()
        self._snap: RunSnapshot | None = None
        self._cards: list[_Card] = []
        gui = client.gui
        self.header = gui.add_markdown("No run selected: start one in the Runs tab.")
        self.show_top = gui.add_dropdown("show top", SHOW_TOP, initial_value=SHOW_TOP[0])
        self.show_top.on_update(guarded(client, "Gallery not redrawn", lambda _: self._redraw(),
                                        self.header))
        self._box = gui.add_folder(None)  # the cards, added later from other threads

    @property
    def shown(self) -> list[Elite]:
        """The elites on the cards, in rank order."""
        with self._lock:
            return [c.elite for c in self._cards if c.elite is not None]

    def show(self, snap: RunSnapshot | None) -> None:
        """Show `snap`'s elites (None: nothing selected)."""
        with self._lock:
            self._snap = snap
            self._redraw()

    def thumbnail_ready(self, key: str) -> None:
        with self._lock:
            if self._snap is not None and any(
                    c.elite is not None and c.thumb != key and
                    card_key(c.elite, self._snap) == key for c in self._cards):
                self._redraw()

    def _redraw(self) -> None:
        with self._lock:
            snap = self._snap
            if snap is None:
                header = "No run selected: start one in the Runs tab."
                elites: tuple[Elite, ...] = ()
            else:
                elites = snap.elites[:int(self.show_top.value)]
                scored = sum(e.auc is not None for e in snap.elites)
                confirmed = sum(e.confirmed for e in snap.elites)
                validated = sum(e.validated for e in snap.elites)
                checked = f", {validated} validated on held-out episodes" if validated else ""
                header = (f"Run **{md_escape(snap.name)}** ({snap.status}): "
                          f"{snap.pool_size} elites, "
                          f"{scored} scored, {confirmed} confirmed{checked}; the best "
                          f"{len(elites)} by M (AUC of S(F)), confirmed where marked.")
                if snap.metric_version != current_metric_version():
                    old = (snap.metric_version or "grasp-v1").split(":")[0]
                    header += (f" **Scored under an older metric ({md_escape(old)}): not "
                               f"comparable with runs of the current one.**")
            if self.header.content != header:
                self.header.content = header
            names = {} if snap is None else {e.id: e.name for e in snap.elites}
            with self._client.atomic():
                while len(self._cards) < len(elites):
                    self._cards.append(self._new_card())
                for rank, card in enumerate(self._cards, start=1):
                    if rank > len(elites):
                        if card.elite is not None:
                            card.elite, card.content, card.thumb = None, "", None
                            for h in (card.image, card.text, card.actions):
                                h.visible = False
                        continue
                    assert snap is not None
                    self._fill(card, rank, elites[rank - 1], snap, names)

    def _new_card(self) -> _Card:
        gui = self._client.gui
        with self._box:
            card = _Card(gui.add_image(_PLACEHOLDER, format="png", visible=False),
                         gui.add_markdown("", visible=False),
                         gui.add_button_group("", ACTIONS, visible=False))

        def click(event: viser.GuiEvent[viser.GuiButtonGroupHandle]) -> None:
            self._click(card, event.target.value)

        card.actions.on_click(guarded(self._client, "Design action failed", click))
        return card

    def _fill(self, card: _Card, rank: int, elite: Elite, snap: RunSnapshot,
              names: dict[int, str]) -> None:
        content = elite_markdown(rank, elite, names, snap.reference, seed_of(elite, snap))
        key = card_key(elite, snap)
        if card.content != content:
            card.text.content = content
            card.content = content
        if card.thumb != key:
            image = self._thumbnail(snap, elite)
            if image is not None:
                card.image.image = image
                card.thumb = key
            elif card.thumb is not None:  # rendering: the placeholder until it is ready
                card.image.image = _PLACEHOLDER
                card.thumb = None
        card.elite = elite
        if not card.text.visible:
            for h in (card.image, card.text, card.actions):
                h.visible = True

    def _click(self, card: _Card, action: str) -> None:
        with self._lock:
            elite, snap = card.elite, self._snap
        if elite is not None and snap is not None:
            self._on_action(action, snap, elite)
