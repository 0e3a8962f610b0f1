"""The viser and websockets internals the studio wraps are where it expects them.

`studio/ui/origin.py` swaps `websockets.asyncio.server.serve` while viser builds its server
(for the Origin, Host and token checks and the message cap), and `studio/ui/uploads.py`
takes over viser's file-transfer handlers. Neither is a public API, so pyproject.toml caps
viser to the tested minor version; when a new one is allowed, these tests say what moved.
"""

from __future__ import annotations

import dataclasses
import inspect
import tomllib

import pytest
import viser
import websockets
import websockets.asyncio.server as ws_server
from conftest import ROOT
from packaging.requirements import Requirement
from packaging.version import Version
from viser import _messages
from viser._gui_api import GuiApi
from viser.infra import _infra

from studio.ui.origin import AccessPolicy, guarded_websocket_server


def _requirement(name: str) -> Requirement:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    (req,) = [Requirement(r) for r in project["dependencies"] if Requirement(r).name == name]
    return req


def test_viser_is_capped_to_the_tested_minor_version_and_this_one_is_in_it():
    spec = _requirement("viser").specifier
    installed = Version(viser.__version__)
    assert installed in spec, f"viser {installed} is outside pyproject's {spec}"
    upper = [s for s in spec if s.operator == "<"]
    assert upper, f"viser is not capped in pyproject.toml ({spec})"
    cap = Version(upper[0].version)
    assert (cap.major, cap.minor) == (installed.major, installed.minor + 1), (
        f"the cap {cap} is not the next minor version after the tested {installed}")


def test_viser_calls_the_websockets_serve_that_origin_py_swaps():
    source = inspect.getsource(_infra)
    # origin.py replaces the module attribute: viser must look it up there at call time
    assert "websockets.asyncio.server.serve(" in source, (
        "viser no longer calls websockets.asyncio.server.serve(...): the studio's Origin "
        "check (studio/ui/origin.py) would not be installed")
    for keyword in ("process_request=", "max_size="):
        assert keyword in source, f"viser's serve call no longer passes {keyword}"
    params = inspect.signature(ws_server.serve).parameters
    assert next(iter(params)) == "handler", list(params)
    for name in ("process_request", "max_size"):
        assert params[name].kind is inspect.Parameter.KEYWORD_ONLY, (name, websockets.__version__)


def test_process_request_gets_what_origin_py_reads():
    conn = ws_server.ServerConnection
    for name in ("respond", "local_address", "remote_address"):
        assert hasattr(conn, name), f"websockets' ServerConnection has no {name}"
    assert list(inspect.signature(conn.respond).parameters)[1:3] == ["status", "text"]
    assert hasattr(websockets.datastructures.Headers, "get_all")
    from websockets.http11 import Request, Response

    assert {f.name for f in dataclasses.fields(Request)} >= {"path", "headers"}
    assert {f.name for f in dataclasses.fields(Response)} >= {"headers"}


def test_building_a_viser_server_installs_the_checks():
    policy = AccessPolicy.for_host("127.0.0.1")
    with guarded_websocket_server(policy):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        assert policy.installed, "viser's server was built without the studio's checks"
    finally:
        server.stop()


@pytest.mark.parametrize("cls,fields", [
    (_messages.FileTransferStartUpload, {"source_component_uuid", "transfer_uuid", "filename",
                                         "size_bytes", "part_count"}),
    (_messages.FileTransferPart, {"transfer_uuid", "part_index", "content"}),
    (_messages.FileTransferPartAck, {"source_component_uuid", "transfer_uuid",
                                     "transferred_bytes", "total_bytes"}),
    (_messages.RemoveNotificationMessage, {"uuid"}),
    (_messages.GuiUpdateMessage, {"uuid", "updates"}),
])
def test_the_messages_uploads_py_reads_and_sends_have_their_fields(cls, fields):
    assert fields <= {f.name for f in dataclasses.fields(cls)}, cls.__name__


def test_the_handlers_uploads_py_takes_over_are_there():
    start = inspect.signature(GuiApi._handle_file_transfer_start).parameters
    assert list(start) == ["self", "client_id", "message"]
    handler = _infra.WebsockMessageHandler
    for name in ("register_handler", "unregister_handler", "queue_message"):
        assert callable(getattr(handler, name, None)), f"viser's {name} moved"
    assert issubclass(_infra.WebsockClientConnection, handler)
    # ClientHandle keeps its connection as `_websock_connection` (no public handle)
    assert "self._websock_connection = conn" in inspect.getsource(viser.ClientHandle.__init__)
