"""Field checks shared by the search's configs: one clear SearchError naming the field, the
value and what is allowed."""

from __future__ import annotations

import math

from studio.errors import SearchError

__all__ = ["check_int", "check_number"]


def check_int(name: str, value: object, low: int, high: int | None = None,
              why: str = "") -> None:
    """`value` is an integer >= low (and <= high when given; booleans are not); `why`, when
    given, is appended to the message in parentheses."""
    ok = not isinstance(value, bool) and isinstance(value, int) and value >= low and \
        (high is None or value <= high)
    if not ok:
        allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
        tail = f" ({why})" if why else ""
        raise SearchError(f"{name} = {value!r}; must be an integer {allowed}{tail}")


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
