"""HandDesign: the frozen DASH hand design, its parameter spec, presets, normalization and JSON."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from studio.errors import DesignError
from studio.text import check_text

__all__ = [
    "FINGERS",
    "FINGERTIPS",
    "MAX_DESIGN_BYTES",
    "MAX_NAME_CHARS",
    "PARAMETERS",
    "PRESETS",
    "SCHEMA_VERSION",
    "SEARCH_CHOICES",
    "SEARCH_NAMES",
    "Fingertip",
    "HandDesign",
    "ParameterSpec",
    "load_design",
    "resolve_design",
    "save_design",
    "check_name",
    "spec_json",
]

SCHEMA_VERSION = 1
"""Version of the design file format `{"schema_version", "name", "parameters"}`."""

MAX_DESIGN_BYTES = 1 << 20
"""Largest design file (or upload) read [bytes]: a design is under 1 kB; larger input is
refused before it is read whole."""
MAX_NAME_CHARS = 64
"""Longest design name (and run name) [characters]."""

Fingertip = Literal["rounded", "wedge", "flat"]
FINGERTIPS: tuple[str, ...] = ("rounded", "wedge", "flat")
FINGERS: tuple[str, ...] = ("index", "middle", "ring", "thumb")


@dataclass(frozen=True)
class ParameterSpec:
    """One design parameter: its name, unit, range and meaning."""

    name: str
    """Key in design files and the `HandDesign` field name."""
    unit: str
    """Unit of the value: `mm`, `deg` or empty for a choice."""
    default: float | str
    """Value of the default design (preset v5)."""
    description: str
    """What the parameter changes on the hand."""
    min: float | None = None
    """Lower bound [unit]; None for a choice parameter."""
    max: float | None = None
    """Upper bound [unit]; None for a choice parameter."""
    choices: tuple[str, ...] | None = None
    """Allowed values of a choice parameter."""
    searchable: bool = True
    """Whether the co-design search varies it: a number is part of the design vector
    (`SEARCH_NAMES`), a choice a categorical gene (`SEARCH_CHOICES`)."""
    source: Literal["paper", "ours"] = "paper"
    """Where the range comes from: the paper's table, or our choice (docs/design-space.md)."""

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "unit": self.unit}
        if self.choices is not None:
            out["choices"] = list(self.choices)
        else:
            out["min"] = self.min
            out["max"] = self.max
        out.update(
            kind="categorical" if self.choices is not None else "continuous",
            default=self.default,
            description=self.description,
            searchable=self.searchable,
            source=self.source,
        )
        return out

    def check(self, value: object) -> float | str:
        """Validate one value; returns it normalized to float (or str for a choice)."""
        if self.choices is not None:
            if not isinstance(value, str) or value not in self.choices:
                raise DesignError(
                    f"parameter '{self.name}' = {_short(value)} is not allowed; "
                    f"allowed: {', '.join(self.choices)}"
                )
            return value
        lo, hi = self.min, self.max
        assert lo is not None and hi is not None
        rng = f"allowed range [{_fmt(lo)}, {_fmt(hi)}] {self.unit}"
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise DesignError(
                f"parameter '{self.name}' = {_short(value)} is not a number; {rng}"
            )
        try:
            v = float(value)
        except OverflowError:  # an integer too large for a float
            raise DesignError(f"parameter '{self.name}' is a number too large; {rng}") from None
        if not math.isfinite(v):
            raise DesignError(f"parameter '{self.name}' = {value!r} is not finite; {rng}")
        # A tolerance of 1e-9 of the range keeps values that went through normalization exact.
        tol = 1e-9 * (hi - lo)
        if v < lo - tol or v > hi + tol:
            raise DesignError(f"parameter '{self.name}' = {_fmt(v)} is out of range; {rng}")
        return min(max(v, lo), hi)


def _fmt(v: float) -> str:
    return f"{v:g}"


def _p(name: str, unit: str, lo: float, hi: float, default: float, desc: str,
       source: Literal["paper", "ours"] = "paper") -> ParameterSpec:
    return ParameterSpec(name, unit, default, desc, lo, hi, source=source)


PARAMETERS: tuple[ParameterSpec, ...] = (
    _p("palm_width", "mm", 69, 99, 84, "Palm plate extent along x (across the fingers)."),
    _p("palm_height", "mm", 69, 99, 84, "Palm plate extent along y (wrist edge to finger edge)."),
    _p("index_x", "mm", 8, 48, 28, "Index finger (ff) base x in the palm frame."),
    _p("index_y", "mm", 64, 84, 84, "Index finger (ff) base y in the palm frame."),
    _p("index_yaw", "deg", 0, 45, 0, "Index finger yaw; positive turns its tip toward -x."),
    _p("middle_x", "mm", -20, 20, 0, "Middle finger (mf) base x in the palm frame."),
    _p("middle_y", "mm", 64, 84, 84, "Middle finger (mf) base y in the palm frame."),
    _p("middle_yaw", "deg", -35, 35, 0, "Middle finger yaw; positive turns its tip toward -x."),
    _p("ring_x", "mm", -56, -16, -28, "Ring finger (rf) base x in the palm frame."),
    _p("ring_y", "mm", 64, 84, 84, "Ring finger (rf) base y in the palm frame."),
    _p("ring_yaw", "deg", -45, 0, 0, "Ring finger yaw; positive turns its tip toward -x."),
    _p("thumb_x", "mm", -20, 45, 30, "Thumb base x on the palm face.", "ours"),
    _p("thumb_y", "mm", 5, 40, 12, "Thumb base y on the palm face.", "ours"),
    _p("thumb_yaw", "deg", -45, 45, 22.5,
       "Thumb yaw about the palm normal; 0 flexes it toward +y, positive toward -x (ring).",
       "ours"),
    _p("proximal_length", "mm", 35, 55, 45, "MCP to PIP joint distance (all fingers)."),
    _p("middle_length", "mm", 8, 28, 20, "PIP to DIP joint distance (all fingers)."),
    _p("distal_length", "mm", 25, 45, 35, "DIP joint to the fingertip's end (all fingers)."),
    _p("finger_width", "mm", 14, 24, 19, "Finger section extent across the finger.", "ours"),
    _p("finger_thickness", "mm", 12, 20, 16,
       "Finger section extent from back to pad (flexion direction).", "ours"),
    ParameterSpec(
        "fingertip", "", "flat",
        "Fingertip shape: rounded dome, wedge (thin palmar edge) or flat pad; a categorical "
        "gene of the search.",
        choices=FINGERTIPS, source="ours",
    ),
)
_SPEC = {p.name: p for p in PARAMETERS}
SEARCH_NAMES: tuple[str, ...] = tuple(p.name for p in PARAMETERS
                                      if p.searchable and p.choices is None)
"""The stable order of the design vector (the searched numbers)."""
SEARCH_CHOICES: tuple[str, ...] = tuple(p.name for p in PARAMETERS
                                        if p.searchable and p.choices is not None)
"""The searched choices (categorical genes): the fingertip."""


@dataclass(frozen=True)
class HandDesign:
    """A DASH hand design in the palm frame of docs/design-space.md (mm, degrees)."""

    palm_width: float = 84.0
    """Palm plate extent along x [mm]."""
    palm_height: float = 84.0
    """Palm plate extent along y [mm]."""
    index_x: float = 28.0
    """Index finger base x [mm]."""
    index_y: float = 84.0
    """Index finger base y [mm]."""
    index_yaw: float = 0.0
    """Index finger yaw, positive turns the tip toward -x [deg]."""
    middle_x: float = 0.0
    """Middle finger base x [mm]."""
    middle_y: float = 84.0
    """Middle finger base y [mm]."""
    middle_yaw: float = 0.0
    """Middle finger yaw [deg]."""
    ring_x: float = -28.0
    """Ring finger base x [mm]."""
    ring_y: float = 84.0
    """Ring finger base y [mm]."""
    ring_yaw: float = 0.0
    """Ring finger yaw [deg]."""
    thumb_x: float = 30.0
    """Thumb base x on the palm face [mm]."""
    thumb_y: float = 12.0
    """Thumb base y on the palm face [mm]."""
    thumb_yaw: float = 22.5
    """Thumb yaw about the palm normal, positive toward the ring finger [deg]."""
    proximal_length: float = 45.0
    """MCP to PIP [mm]."""
    middle_length: float = 20.0
    """PIP to DIP [mm]."""
    distal_length: float = 35.0
    """DIP to fingertip end [mm]."""
    finger_width: float = 19.0
    """Finger section width [mm]."""
    finger_thickness: float = 16.0
    """Finger section thickness (back to pad) [mm]."""
    fingertip: Fingertip = "flat"
    """Fingertip shape: rounded, wedge or flat."""
    name: str = field(default="custom", compare=False)
    """Display name; not a parameter and not compared."""

    def __post_init__(self) -> None:
        for spec in PARAMETERS:
            value = spec.check(getattr(self, spec.name))
            object.__setattr__(self, spec.name, value)
        check_name(self.name)

    # ---- views ---------------------------------------------------------------------------
    def parameters(self) -> dict[str, float | str]:
        """All parameters by name, in spec order."""
        return {p.name: getattr(self, p.name) for p in PARAMETERS}

    def vector(self) -> np.ndarray:
        """The searchable parameters in `SEARCH_NAMES` order [mm, deg]."""
        return np.array([getattr(self, n) for n in SEARCH_NAMES], dtype=float)  # (D,)

    def normalized(self) -> np.ndarray:
        """The design vector scaled to [0, 1]^D by each parameter's range."""
        return normalize(self.vector())

    def finger_base(self, finger: str) -> tuple[float, float, float]:
        """(x [mm], y [mm], yaw [deg]) of a finger's base, thumb included."""
        if finger not in FINGERS:
            raise DesignError(f"unknown finger {finger!r}; allowed: {', '.join(FINGERS)}")
        return (getattr(self, f"{finger}_x"), getattr(self, f"{finger}_y"),
                getattr(self, f"{finger}_yaw"))

    # ---- constructors --------------------------------------------------------------------
    @classmethod
    def from_parameters(cls, params: Mapping[str, object], name: str = "custom",
                        *, partial: bool = False) -> HandDesign:
        """Build from a name -> value mapping; every parameter is required unless `partial`."""
        if not isinstance(params, Mapping):
            raise DesignError(f"'parameters' must be an object of name: value, got "
                              f"{_short(params)}")
        unknown = [k for k in params if k not in _SPEC]
        if unknown:
            raise DesignError(
                f"unknown parameter {_short(unknown[0])}; allowed: {', '.join(_SPEC)}"
            )
        for key, value in params.items():
            _SPEC[key].check(value)
        if not partial:
            missing = [k for k in _SPEC if k not in params]
            if missing:
                spec = _SPEC[missing[0]]
                allowed = (", ".join(spec.choices) if spec.choices
                           else f"[{_fmt(spec.min or 0)}, {_fmt(spec.max or 0)}] {spec.unit}")
                raise DesignError(f"missing parameter '{missing[0]}'; allowed: {allowed}")
        base = dataclasses.asdict(PRESETS["v5"]) if partial else {}
        base.update(params)
        base["name"] = name
        return cls(**base)

    @classmethod
    def from_vector(cls, vec: Sequence[float] | np.ndarray, fingertip: Fingertip = "flat",
                    name: str = "custom") -> HandDesign:
        """Build from a design vector in `SEARCH_NAMES` order."""
        arr = np.asarray(vec, dtype=float)
        if arr.shape != (len(SEARCH_NAMES),):
            raise DesignError(
                f"design vector has shape {arr.shape}; expected ({len(SEARCH_NAMES)},)"
            )
        lo, hi = bounds()
        arr = np.clip(arr, lo, hi)
        return cls(**dict(zip(SEARCH_NAMES, arr.tolist(), strict=True)), fingertip=fingertip,
                   name=name)

    @classmethod
    def from_normalized(cls, unit: Sequence[float] | np.ndarray, fingertip: Fingertip = "flat",
                        name: str = "custom") -> HandDesign:
        return cls.from_vector(denormalize(np.asarray(unit, dtype=float)), fingertip, name)

    # ---- JSON ----------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {"schema_version": SCHEMA_VERSION, "name": self.name,
                "parameters": self.parameters()}

    @classmethod
    def from_json(cls, doc: object, source: str = "design") -> HandDesign:
        """Parse a design document (already decoded JSON)."""
        if not isinstance(doc, dict):
            raise DesignError(f"{source}: a design file is a JSON object, got {type(doc).__name__}")
        version = doc.get("schema_version")
        if version != SCHEMA_VERSION:
            raise DesignError(
                f"{source}: schema_version = {_short(version)} is not supported; "
                f"allowed: {SCHEMA_VERSION}"
            )
        extra = sorted(set(doc) - {"schema_version", "name", "parameters"})
        if extra:
            raise DesignError(
                f"{source}: unknown key {_short(extra[0])}; allowed: schema_version, name, "
                f"parameters"
            )
        if "parameters" not in doc:
            raise DesignError(f"{source}: missing key 'parameters'")
        name = doc.get("name", "custom")
        if not isinstance(name, str) or not name:
            raise DesignError(f"{source}: 'name' = {_short(name)} must be a non-empty string")
        try:
            check_name(name)
        except DesignError as exc:
            raise DesignError(f"{source}: {exc}") from None
        return cls.from_parameters(doc["parameters"], name=name)


def check_name(name: object) -> str:
    """A design name: a string of at most MAX_NAME_CHARS characters (DesignError if not)."""
    if not isinstance(name, str):
        raise DesignError(f"design name {_short(name)} is not a string")
    check_text(name, "design name", DesignError)
    if len(name) > MAX_NAME_CHARS:
        raise DesignError(f"design name {_short(name)} has {len(name)} characters; allowed: "
                          f"at most {MAX_NAME_CHARS}")
    return name


def _short(value: object, limit: int = 40) -> str:
    """repr of a value cut to `limit` characters, for error messages about huge input."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def bounds() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the design vector [mm, deg]."""
    lo = np.array([_SPEC[n].min for n in SEARCH_NAMES], dtype=float)
    hi = np.array([_SPEC[n].max for n in SEARCH_NAMES], dtype=float)
    return lo, hi


def normalize(vec: np.ndarray) -> np.ndarray:
    """Scale design vectors (..., D) to [0, 1] per parameter range."""
    lo, hi = bounds()
    unit: np.ndarray = (np.asarray(vec, dtype=float) - lo) / (hi - lo)
    return unit


def denormalize(unit: np.ndarray) -> np.ndarray:
    """Inverse of `normalize`."""
    lo, hi = bounds()
    vec: np.ndarray = lo + np.asarray(unit, dtype=float) * (hi - lo)
    return vec


PRESETS: dict[str, HandDesign] = {
    # Thumb placements follow the paper's text (docs/design-space.md): v3 at the index-side
    # bottom corner opposing the index finger, v5 the same rotated 22.5 deg toward the ring
    # finger, v6/v7 at the bottom middle of the palm.
    "v3": HandDesign(thumb_yaw=0.0, fingertip="wedge", name="v3"),
    "v5": HandDesign(thumb_yaw=22.5, fingertip="flat", name="v5"),
    "v6": HandDesign(palm_width=92, palm_height=74, ring_x=-36, thumb_x=0, thumb_yaw=0,
                     middle_length=18, fingertip="rounded", name="v6"),
    "v7": HandDesign(palm_width=92, palm_height=74, index_x=29, index_y=83, index_yaw=2.9,
                     ring_x=-36, ring_y=83, ring_yaw=-2.9, thumb_x=0, thumb_yaw=0,
                     middle_length=18, fingertip="rounded", name="v7"),
}


def spec_json() -> dict[str, Any]:
    """The document `studio params --json` prints."""
    return {
        "schema_version": SCHEMA_VERSION,
        "parameters": [p.to_json() for p in PARAMETERS],
        "presets": {k: v.parameters() for k, v in PRESETS.items()},
    }


def load_design(path: str | os.PathLike[str]) -> HandDesign:
    """Read a design file; every failure is a DesignError naming the file.

    Files over MAX_DESIGN_BYTES are refused before they are read whole.
    """
    p = Path(path)
    too_big = (f"design file {str(p)!r} is larger than {MAX_DESIGN_BYTES} bytes; a design "
               f"file is a small JSON document (allowed: at most {MAX_DESIGN_BYTES} bytes)")
    try:
        with open(p, "rb") as fh:
            if os.fstat(fh.fileno()).st_size > MAX_DESIGN_BYTES:
                raise DesignError(too_big)
            data = fh.read(MAX_DESIGN_BYTES + 1)
    except OSError as exc:
        raise DesignError(f"cannot read design file {str(p)!r}: "
                          f"{exc.strerror or exc}") from None
    if len(data) > MAX_DESIGN_BYTES:
        raise DesignError(too_big)
    return parse_design(data, source=str(p))


def parse_design(text: str | bytes, source: str = "design") -> HandDesign:
    """Parse design JSON text (strict: NaN and Infinity are rejected; at most
    MAX_DESIGN_BYTES; every failure is one DesignError naming `source`)."""

    def _no_const(tok: str) -> None:
        raise DesignError(
            f"{source}: {tok} is not allowed in a design file (numbers must be finite)"
        )

    size = len(text)
    if isinstance(text, str) and size <= MAX_DESIGN_BYTES < 4 * size:
        size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_DESIGN_BYTES:
        raise DesignError(f"{source}: larger than {MAX_DESIGN_BYTES} bytes; a design file is "
                          f"a small JSON document (allowed: at most {MAX_DESIGN_BYTES} bytes)")
    if isinstance(text, (bytes, bytearray)):
        try:  # UTF-8 (or the UTF-16/32 with BOM that json.loads itself accepts for bytes)
            text = bytes(text).decode(json.detect_encoding(text))
        except UnicodeDecodeError as exc:
            raise DesignError(f"{source}: not UTF-8 text (byte {exc.start}); a design file "
                              f"is UTF-8 JSON") from None
    try:
        doc = json.loads(text, parse_constant=_no_const)
    except DesignError:
        raise
    except json.JSONDecodeError as exc:
        raise DesignError(
            f"{source}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except RecursionError:
        raise DesignError(f"{source}: JSON nested too deeply; a design file is an object of "
                          f"name: value parameters") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        msg = str(exc).split(";")[0].split(":")[0]
        raise DesignError(f"{source}: not a valid design file: {msg}") from None
    check_text(doc, source, DesignError)  # e.g. a name "\ud800": valid JSON, not UTF-8
    return HandDesign.from_json(doc, source=source)


def resolve_design(ref: str) -> HandDesign:
    """A preset name (v3, v5, v6, v7) or the path of a design file."""
    if ref in PRESETS:
        return PRESETS[ref]
    if ref.endswith(".json") or os.path.sep in ref or Path(ref).exists():
        return load_design(ref)
    raise DesignError(
        f"design {ref!r} is neither a preset nor a .json file; presets: {', '.join(PRESETS)}"
    )


def save_design(design: HandDesign, path: str | os.PathLike[str]) -> Path:
    """Write a design file atomically."""
    from studio.atomic import write_bytes_atomic

    data = (json.dumps(design.to_json(), indent=2) + "\n").encode()
    return write_bytes_atomic(Path(path), data)


