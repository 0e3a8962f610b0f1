"""Field checks shared by the search's configs: one clear SearchError naming the field, the
value and what is allowed."""

from __future__ import annotations

import math

from studio.errors import SearchError

__all__ = ["check_int", "check_number"]


def check_int(name: str, value: object, low: int) -> None:
    """`value` is an integer >= low (booleans are not)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SearchError(f"{name} = {value!r}; must be an integer >= {low}")


def check_number(name: str, value: object, what: str, low: float, high: float, *,
                 low_open: bool = False, high_open: bool = False) -> None:
    """`value` is a finite number in the interval; `what` says which, for the message."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and \
        math.isfinite(value)
    if ok:
        v = float(value)  # type: ignore[arg-type]
        ok = (v > low if low_open else v >= low) and (v < high if high_open else v <= high)
    if not ok:
        raise SearchError(f"{name} = {value!r}; must be {what}")
