"""The trust boundary in a real browser (Debian's Chromium): hostile names render as text,
a large upload is refused with a message, and the token URL opens a working tab."""

from __future__ import annotations

import json
import time

from browser_helpers import skip_without_chromium  # noqa: E402

from studio.design import PRESETS
from studio.ui.app import Studio
from studio.ui.browser import close_notifications, headless_page

skip_without_chromium()

EVIL = "<img src=x id=pwn onerror=1><a id=pwn2 href=javascript:0>a</a>"  # <= 64 characters


def wait_for(predicate, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def test_names_render_as_text_and_large_uploads_are_refused(tmp_path):
    studio = Studio(port=0, physics=False, runs_dir=None)
    try:
        with headless_page(f"http://127.0.0.1:{studio.port}") as page:
            page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
            close_notifications(page)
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
            page.wait_for_timeout(500)
            text = page.inner_text("body")
            assert "Uploading big.json" not in text  # its toast was taken down
            assert not session.client.gui._current_file_upload_states
            # The upload button works again: a good file still loads.
            good = tmp_path / "good.json"
            good.write_text(json.dumps(PRESETS["v3"].to_json()))
            page.locator("input[type=file]").set_input_files(str(good))
            wait_for(lambda: session.history.current == PRESETS["v3"])
    finally:
        studio.stop()


def test_the_token_url_opens_a_working_tab_and_the_bare_url_does_not():
    studio = Studio(host="0.0.0.0", port=0, physics=False, runs_dir=None)
    try:
        with headless_page(f"http://127.0.0.1:{studio.port}/") as page:
            assert "a valid token is required" in page.content()
            page.goto(studio.url)  # the page sets the cookie the WebSocket then carries
            page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
            wait_for(lambda: len(studio.sessions) == 1)
    finally:
        studio.stop()
