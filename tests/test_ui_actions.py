"""Every UI action ends in a result or a one-line error: the `guarded` wrapper, and design
JSON that used to raise something other than a StudioError."""

from __future__ import annotations

import logging
from types import SimpleNamespace

import pytest

from studio.design import PRESETS, parse_design
from studio.errors import DesignError, SearchError
from studio.ui.actions import MAX_MESSAGE_CHARS, error_line, guarded


class FakeClient:
    def __init__(self) -> None:
        self.notes: list[tuple[str, str, str]] = []

    def add_notification(self, title, body, color=None, auto_close_seconds=None):
        self.notes.append((title, body, color))


def test_studio_error_shows_its_message_on_the_status_and_a_toast():
    client, status = FakeClient(), SimpleNamespace(content="Starting run **x**...")

    def launch(_event):
        raise SearchError("run name '<x>' is not allowed")

    assert guarded(client, "Search not launched", launch, status)(object()) is None
    assert client.notes == [("Search not launched", "run name '<x>' is not allowed", "red")]
    assert status.content == "**Search not launched:** run name \\'\\<x\\>\\' is not allowed"


def test_other_exceptions_are_an_internal_error_line_and_a_logged_traceback(caplog):
    client, status = FakeClient(), SimpleNamespace(content="Starting run...")

    def start():
        raise KeyError("policy\nsecond line")

    with caplog.at_level(logging.ERROR, logger="studio.ui"):
        guarded(client, "Search not launched", start, status)()
    (title, body, _), = client.notes
    assert body == "internal error: KeyError: 'policy\\nsecond line'"
    assert "\n" not in status.content and "Starting" not in status.content
    (record,) = caplog.records
    assert record.exc_info is not None and "Traceback" in caplog.text
    assert "KeyError" in caplog.text


def test_results_pass_through_and_the_line_is_short():
    client = FakeClient()
    assert guarded(client, "t", lambda a, b=1: a + b)(1, b=2) == 3
    assert not client.notes
    line = error_line(ValueError("x" * 10000))
    assert len(line) == MAX_MESSAGE_CHARS and line.endswith("...")
    assert error_line(RecursionError()) == "internal error: RecursionError"


def test_a_gone_tab_does_not_raise_from_the_wrapper(caplog):
    class Gone:
        def add_notification(self, *a, **k):
            raise RuntimeError("client disconnected")

    with caplog.at_level(logging.ERROR, logger="studio.ui"):
        guarded(Gone(), "t", lambda: 1 / 0)()
    assert "could not show an error" in caplog.text


@pytest.mark.parametrize("text,words", [
    ("[" * 100000, "nested too deeply"),
    ('{"schema_version": 1, "name": "x", "parameters": {"palm_width": ' + "9" * 5000 + "}}",
     "not a valid design file"),
    ('{"schema_version": 1, "name": "x", "parameters": {"palm_width": ' + "9" * 400 + "}}",
     "is a number too large"),
])
def test_hostile_design_json_is_a_design_error(text, words):
    with pytest.raises(DesignError, match=words):
        parse_design(text, source="up.json")


def test_constant_check_still_names_the_constant():
    doc = PRESETS["v5"].to_json()
    text = str(doc).replace("'", '"').replace("84.0", "NaN", 1)
    with pytest.raises(DesignError, match="NaN is not allowed"):
        parse_design(text)
