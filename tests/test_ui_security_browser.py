"""The trust boundary in a real browser (Debian's Chromium): hostile names render as text,
a large upload is refused with a message, and the token URL opens a working tab."""

from __future__ import annotations

import json

from conftest import wait_for

from studio.design import PRESETS
from studio.ui.app import Studio

STUDIO_OPTIONS = {"physics": False, "runs_dir": None}
"""The module's studio (tests/conftest.py): the editor only."""

EVIL = "<img src=x id=pwn onerror=1><a id=pwn2 href=javascript:0>a</a>"  # <= 64 characters


def test_names_render_as_text_and_large_uploads_are_refused(page, studio, tmp_path):
    (session,) = studio.sessions.values()
    doc = PRESETS["v6"].to_json()
    doc["name"] = EVIL
    evil = tmp_path / "evil.json"
    evil.write_text(json.dumps(doc))
    page.locator("input[type=file]").set_input_files(str(evil))
    wait_for(lambda: session.history.current.name == EVIL)
    # The page shows the name's characters, and made no element of them.
    page.wait_for_function("text => document.body.innerText.includes(text)",
                           arg=f"Loaded {EVIL}.", timeout=20000)
    assert page.locator("#pwn").count() == 0 and page.locator("#pwn2").count() == 0

    big = tmp_path / "big.json"
    big.write_bytes(b" " * 1_500_000 + json.dumps(PRESETS["v3"].to_json()).encode())
    page.locator("input[type=file]").set_input_files(str(big))
    page.wait_for_function("text => document.body.innerText.includes(text)",
                           arg="is too large for a design file", timeout=20000)
    assert session.history.current.name == EVIL  # unchanged
    # its toast is taken down, and the server forgets the transfer
    page.wait_for_function("text => !document.body.innerText.includes(text)",
                           arg="Uploading big.json", timeout=10000)
    wait_for(lambda: not session.client.gui._current_file_upload_states, 10,
             "the refused transfer to be dropped")
    # The upload button works again: a good file still loads.
    good = tmp_path / "good.json"
    good.write_text(json.dumps(PRESETS["v3"].to_json()))
    page.locator("input[type=file]").set_input_files(str(good))
    wait_for(lambda: session.history.current == PRESETS["v3"], what="the good file")


def test_the_token_url_opens_a_working_tab_and_the_bare_url_does_not(open_browser):
    studio = Studio(host="0.0.0.0", port=0, physics=False, runs_dir=None)
    try:
        with open_browser(f"http://127.0.0.1:{studio.port}/") as page:
            assert "a valid token is required" in page.content()
            page.goto(studio.url)  # the page sets the cookie the WebSocket then carries
            page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
            wait_for(lambda: len(studio.sessions) == 1, what="the tab's session")
    finally:
        studio.stop()
