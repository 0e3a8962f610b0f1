"""The server's trust boundary, driven by a raw WebSocket client (the `websockets` package
viser uses): Origin and Host checks, the access token, message and upload caps, and the
runs panel's pool JSON, which from the browser may only name files in the runs folder or
the shipped experts."""

from __future__ import annotations

import http.client
import json

import msgspec
import pytest
import viser
from conftest import wait_for
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from studio.errors import SearchError
from studio.search.config import PoolEntry, SearchConfig
from studio.search.pool import confine_entry, create_run
from studio.ui.app import Studio
from studio.ui.editor import MAX_UPLOAD_BYTES
from studio.ui.origin import MAX_MESSAGE_BYTES, AccessPolicy, is_loopback

PROTOCOL = [f"viser-v{viser.__version__}"]


def ws(port: int, origin: str | None = None, path: str = "/", **kw):
    return connect(f"ws://127.0.0.1:{port}{path}", origin=origin, subprotocols=PROTOCOL,
                   open_timeout=10, **kw)


def hello(conn) -> None:
    """What viser's page sends first: its camera (viser opens the tab's session on it)."""
    _send(conn, {"type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0),
                 "position": (0.0, 0.0, 1.0), "fov": 1.0, "near": 0.01, "far": 100.0,
                 "image_height": 600, "image_width": 800, "look_at": (0.0, 0.0, 0.0),
                 "up_direction": (0.0, 0.0, 1.0)})


def refused(port: int, **kw) -> int:
    """The HTTP status a handshake was refused with (fails if it was accepted)."""
    with pytest.raises(InvalidStatus) as info:
        with ws(port, **kw):
            pass
    return info.value.response.status_code


def plain(markdown: str) -> str:
    """Markdown's text without md_escape's backslashes."""
    return markdown.replace("\\", "")


STUDIO_OPTIONS = {"physics": False}
"""The module's `studio` (tests/conftest.py): no physics, an empty runs folder."""


# ---- Origin and Host ------------------------------------------------------------------------
def test_foreign_and_null_origins_are_refused_before_the_socket_opens(studio):
    assert refused(studio.port, origin="http://evil.example.com") == 403
    assert refused(studio.port, origin="null") == 403
    # Same host, another port: another local site.
    assert refused(studio.port, origin="http://127.0.0.1:1") == 403
    assert not studio.sessions


def test_own_origin_and_no_origin_are_accepted_and_get_data(studio):
    for origin in (f"http://127.0.0.1:{studio.port}", None):
        with ws(studio.port, origin=origin) as conn:
            assert conn.recv(timeout=10)  # the scene
            hello(conn)
            wait_for(lambda: len(studio.sessions) == 1)  # and the tab's panels
        wait_for(lambda: not studio.sessions)


def test_dns_rebinding_host_is_refused(studio):
    # A page of evil.example.com that resolves to 127.0.0.1 talks to us as its own origin.
    import socket

    evil = f"evil.example.com:{studio.port}"
    sock = socket.create_connection(("127.0.0.1", studio.port))
    with pytest.raises(InvalidStatus) as info:
        connect(f"ws://{evil}/", sock=sock, origin=f"http://{evil}", subprotocols=PROTOCOL)
    assert info.value.response.status_code == 403
    assert refused(studio.port, additional_headers={"Host": evil}) == 403  # two Hosts
    page = http.client.HTTPConnection("127.0.0.1", studio.port, timeout=10)
    page.request("GET", "/", headers={"Host": evil})
    assert page.getresponse().status == 403
    page.close()


def test_check_rules():
    from websockets.datastructures import Headers

    local = AccessPolicy.for_host("127.0.0.1")
    assert local.token is None and local.loopback

    def ws_headers(host: str, origin: str | None) -> Headers:
        h = Headers(Host=host, Upgrade="websocket")
        if origin is not None:
            h["Origin"] = origin
        return h

    # An SSH tunnel (-L 9000:localhost:8080): page and socket at localhost:9000.
    assert local.check("/", ws_headers("localhost:9000", "http://localhost:9000"), 8080) is None
    assert local.check("/", ws_headers("[::1]:8080", "http://[::1]:8080"), 8080) is None
    assert local.check("/", ws_headers("127.0.0.1:8080", "http://localhost:8080"), 8080)
    assert local.check("/", ws_headers("127.0.0.1:8080", "https://127.0.0.1:8080.evil.com"),
                       8080)
    two = ws_headers("127.0.0.1:8080", "http://127.0.0.1:8080")
    two["Origin"] = "http://evil.example.com"
    assert local.check("/", two, 8080) == "more than one Origin header"
    # Not only on an upgrade spelled as viser expects it.
    odd = Headers(Host="127.0.0.1:8080", Upgrade="WebSocket", Origin="http://evil.example.com")
    assert local.check("/", odd, 8080)
    assert local.check("/", Headers(Host="127.0.0.1:8080", Origin="null"), 8080)
    assert is_loopback("127.0.0.2") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("") and not is_loopback("10.0.0.1")
    assert AccessPolicy.for_host("0.0.0.0").token  # any other binding gets a token


@pytest.mark.parametrize("host", ["[::1]evil.example.com", "[::1]:8080evil.example.com",
                                  "[::1].evil.example.com:8080", "localhost:8080/evil",
                                  "127.0.0.1 evil.example.com", "[::1]:", "[evil]:8080",
                                  "localhost@evil.example.com"])
def test_a_host_header_is_parsed_whole(host):
    """The probe's `Host: [::1]evil.example.com` was taken as [::1] (the parser stopped at
    the bracket); a Host is a name or address and at most a port, or it is refused."""
    from websockets.datastructures import Headers

    for policy in (AccessPolicy.for_host("127.0.0.1"), AccessPolicy.for_host("0.0.0.0", "t")):
        reason = policy.check("/?token=t", Headers(Host=host, Upgrade="websocket"), 8080)
        assert reason is not None and "Host" in reason, (host, reason)
    local = AccessPolicy.for_host("127.0.0.1")
    for good in ("[::1]", "[::1]:8080", "localhost", "127.0.0.1:9000"):
        assert local.check("/", Headers(Host=good), 8080) is None, good


# ---- the token --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def open_studio():
    st = Studio(host="0.0.0.0", port=0, physics=False, runs_dir=None)
    yield st
    st.stop()


def _get(port: int, path: str, headers: dict[str, str] | None = None):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", path, headers=headers or {})
    resp = conn.getresponse()
    resp.read()
    conn.close()
    return resp


def test_token_is_required_on_the_page(open_studio):
    port, token = open_studio.port, open_studio.token
    assert token and len(token) >= 40 and open_studio.url.endswith(f"/?token={token}")
    assert _get(port, "/").status == 403
    assert _get(port, "/?token=wrong").status == 403
    ok = _get(port, f"/?token={token}")
    assert ok.status == 200
    cookie = ok.getheader("Set-Cookie")
    assert f"={token}" in cookie and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    name = open_studio.access.cookie_name(port)
    assert _get(port, "/", {"Cookie": f"{name}={token}"}).status == 200


def test_token_is_required_on_the_socket(open_studio):
    port, token = open_studio.port, open_studio.token
    name = open_studio.access.cookie_name(port)
    origin = f"http://127.0.0.1:{port}"
    assert refused(port, origin=origin) == 403
    assert refused(port, origin=origin, path="/?token=wrong") == 403
    assert refused(port, origin=origin, additional_headers={"Cookie": f"{name}=wrong"}) == 403
    # The right token, with the right Origin only.
    assert refused(port, origin="http://evil.example.com", path=f"/?token={token}") == 403
    for kw in ({"path": f"/?token={token}"},
               {"additional_headers": {"Cookie": f"other=1; {name}={token}"}}):
        with ws(port, origin=origin, **kw) as conn:
            assert conn.recv(timeout=10)
        wait_for(lambda: not open_studio.sessions)


def test_serve_prints_the_token_url_and_a_warning(monkeypatch, capsys):
    import threading
    import types

    from studio.ui import app

    class Event:  # serve() waits on an Event until Ctrl+C: press it at once
        def wait(self, timeout=None):
            raise KeyboardInterrupt

    monkeypatch.setattr(app, "threading", types.SimpleNamespace(Event=Event,
                                                                 Lock=threading.Lock))
    app.serve("0.0.0.0", 0, runs_dir=None)
    out = capsys.readouterr()
    assert "?token=" in out.out and "WARNING" in out.err
    app.serve("127.0.0.1", 0, runs_dir=None)
    out = capsys.readouterr()
    assert "token" not in out.out and "WARNING" not in out.err


# ---- caps ---------------------------------------------------------------------------------
def _session(studio, conn):
    hello(conn)
    wait_for(lambda: len(studio.sessions) == 1)
    (session,) = studio.sessions.values()
    return session


def _send(conn, message: dict) -> None:
    conn.send(msgspec.msgpack.encode(message))


def test_messages_over_the_cap_close_the_socket(studio):
    with ws(studio.port) as conn:
        _session(studio, conn)
        conn.send(b"\x00" * (MAX_MESSAGE_BYTES + 1))
        with pytest.raises(ConnectionClosed) as info:
            while True:
                conn.recv(timeout=10)
        assert info.value.rcvd is not None and info.value.rcvd.code == 1009  # too big
    wait_for(lambda: not studio.sessions)


def test_large_upload_is_refused_when_announced(studio):
    with ws(studio.port) as conn:
        session = _session(studio, conn)
        editor = session.editor
        uuid = editor.upload._impl.uuid
        start = {"type": "FileTransferStartUpload", "source_component_uuid": uuid,
                 "transfer_uuid": "t-big", "filename": "big<b>.json",
                 "mime_type": "application/json", "part_count": 100,
                 "size_bytes": 50 * 1024 * 1024}
        _send(conn, start)
        _send(conn, {"type": "FileTransferPart", "source_component_uuid": uuid,
                     "transfer_uuid": "t-big", "part_index": 0,
                     "content": b"[" * (512 * 1024)})
        wait_for(lambda: "too large" in editor.message.content)
        assert f"at most {MAX_UPLOAD_BYTES} bytes" in plain(editor.message.content)
        assert "big_b_.json: 52428800 bytes" in plain(editor.message.content)
        # Nothing of it is kept: no transfer state, no buffered part.
        assert not session.client.gui._current_file_upload_states
        # A design file under the cap still loads.
        doc = json.dumps({"schema_version": 1, "name": "ok-upload",
                          "parameters": dict(editor.design.parameters())}).encode()
        _send(conn, {**start, "transfer_uuid": "t-ok", "part_count": 1,
                     "size_bytes": len(doc), "filename": "ok.json"})
        _send(conn, {"type": "FileTransferPart", "source_component_uuid": uuid,
                     "transfer_uuid": "t-ok", "part_index": 0, "content": doc})
        wait_for(lambda: session.history.current.name == "ok-upload")
    wait_for(lambda: not studio.sessions)


def _upload(conn, uuid: str, transfer: str, doc: bytes) -> None:
    _send(conn, {"type": "FileTransferStartUpload", "source_component_uuid": uuid,
                 "transfer_uuid": transfer, "filename": f"{transfer}.json",
                 "mime_type": "application/json", "part_count": 1, "size_bytes": len(doc)})
    _send(conn, {"type": "FileTransferPart", "source_component_uuid": uuid,
                 "transfer_uuid": transfer, "part_index": 0, "content": doc})


def test_an_upload_that_is_not_valid_unicode_is_refused_with_a_message(studio):
    """A design named "\\ud800" (valid JSON, not UTF-8 text) used to close the tab's socket
    (1011) with no message: it is refused in one line, and the tab goes on."""
    with ws(studio.port) as conn:
        session = _session(studio, conn)
        editor = session.editor
        uuid = editor.upload._impl.uuid
        params = dict(editor.design.parameters())
        bad = json.dumps({"schema_version": 1, "name": "\ud800", "parameters": params})
        _upload(conn, uuid, "t-surrogate", bad.encode())
        wait_for(lambda: "not valid Unicode" in plain(editor.message.content))
        assert "t-surrogate.json: the text 'ud800' is not valid Unicode" in \
            plain(editor.message.content)
        ok = json.dumps({"schema_version": 1, "name": "after", "parameters": params})
        _upload(conn, uuid, "t-after", ok.encode())  # the same socket still works
        wait_for(lambda: session.history.current.name == "after")
    wait_for(lambda: not studio.sessions)


# ---- pool JSON from the browser -------------------------------------------------------------
def test_pool_paths_outside_the_runs_folder_are_refused_alike(tmp_path):
    from studio.policies.experts import POLICY_DIR

    runs = tmp_path / "runs"
    (runs / "a").mkdir(parents=True)
    outside = tmp_path / "secret.json"
    outside.write_text('{"api_key": 1}')
    (runs / "a" / "link.json").symlink_to(outside)
    roots = (runs, POLICY_DIR)
    messages = []
    for design, policy in ((str(outside), None), (str(tmp_path / "missing.json"), None),
                           ("v5", "/etc/passwd"), ("v5", "/etc/no-such-file.pt"),
                           (str(runs / "a" / "link.json"), None),
                           (str(runs / ".." / "secret.json"), None), ("passwd", None)):
        with pytest.raises(SearchError) as info:
            confine_entry(PoolEntry(design, policy), roots, "pool JSON")
        text = str(info.value)
        assert "not allowed" in text and "exist" not in text and "api_key" not in text
        messages.append(text.replace(design, "X").replace(policy or "", "X"))
    assert len(set(messages)) == 2  # design or policy: the same words, existing or not
    inside = confine_entry(PoolEntry(str(runs / "a" / "d.json"), str(POLICY_DIR / "v5.pt")),
                           roots, "pool JSON")
    assert inside == PoolEntry(str((runs / "a" / "d.json").resolve()),
                               str((POLICY_DIR / "v5.pt").resolve()))
    assert confine_entry(PoolEntry("v3"), roots, "pool JSON") == PoolEntry("v3")


def test_a_non_checkpoint_policy_is_a_search_error(tmp_path):
    text = tmp_path / "runs" / "notes.pt"
    text.parent.mkdir()
    text.write_text("root:x:0:0:root:/root:/bin/bash\n")
    config = SearchConfig.for_budget("tiny", initial_pool=(PoolEntry("v5", str(text)),))
    with pytest.raises(SearchError, match="not a policy checkpoint|not a readable"):
        create_run(tmp_path / "runs" / "r", config)


def test_runs_panel_refuses_outside_pool_paths_and_never_hangs(studio, monkeypatch):
    with ws(studio.port) as conn:
        panel = _session(studio, conn).runs
        panel.pool_json.value = json.dumps([{"design": "v5", "policy": "/etc/passwd"}])
        panel._launch()
        msg = plain(panel.message.content)
        assert "Search not launched" in msg and "not allowed" in msg and "exist" not in msg

        # Anything unexpected while starting still ends the "Starting run..." message.
        def boom(name, config):
            raise RuntimeError("disk on fire")

        monkeypatch.setattr(panel._watcher, "launch", boom)
        panel.pool_json.value = ""
        panel._launch()
        wait_for(lambda: "internal error" in plain(panel.message.content))
        assert "RuntimeError: disk on fire" in plain(panel.message.content)
        assert not panel.launch.disabled
        # Deeply nested or huge-number pool JSON: a one-line message, not silence.
        for text in ("[" * 100000, "[" + "9" * 5000 + "]"):
            panel.message.content = ""
            panel.pool_json.value = text
            panel._launch()
            assert plain(panel.message.content).startswith("**Search not launched:** pool JSON")
    wait_for(lambda: not studio.sessions)


# ---- the port and the banner ----------------------------------------------------------------
class _CtrlC:  # serve() waits on an Event until Ctrl+C: press it at once
    def wait(self, timeout=None):
        raise KeyboardInterrupt


def test_a_port_in_use_is_one_line_and_port_0_takes_any_free_one(studio, capsys, monkeypatch):
    import threading
    import types

    from studio.cli import main
    from studio.ui import app

    # where a taken port is not caught, serve() serves elsewhere and returns at once (0)
    monkeypatch.setattr(app, "threading", types.SimpleNamespace(Event=_CtrlC,
                                                                 Lock=threading.Lock))
    assert main(["serve", "--port", str(studio.port), "--no-demo", "--runs-dir",
                 str(studio.runs.runs_dir)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert captured.out == ""  # nothing of viser's either
    assert len(err) == 1 and err[0].startswith(
        f"studio serve: error: port {studio.port} is in use (the next free one was "), err
    assert err[0].endswith("choose another --port, or --port 0 for any free port"), err
    other = Studio(port=0, physics=False, runs_dir=None)
    try:
        assert other.port not in (0, studio.port)
    finally:
        other.stop()


def test_no_url_without_the_token_is_printed_off_loopback(monkeypatch, capsys):
    import re
    import threading
    import types

    from studio.ui import app

    monkeypatch.setattr(app, "threading", types.SimpleNamespace(Event=_CtrlC,
                                                                 Lock=threading.Lock))
    app.serve("0.0.0.0", 0, runs_dir=None)
    out = capsys.readouterr()
    urls = re.findall(r"(?:https?|wss?)://\S+", out.out + out.err)
    assert urls and all("?token=" in u for u in urls), urls
