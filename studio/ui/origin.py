"""Who may talk to the studio's server: the Origin check, the access token, the message cap.

viser serves its page and its WebSocket from one `websockets` server and offers no hook for
either, so `guarded_websocket_server` puts our checks into the `process_request` (and the
`max_size`) of the `websockets.asyncio.server.serve` call viser makes while the
`viser.ViserServer` is being constructed (a scoped replacement of that one function, behind
a lock; `AccessPolicy.installed` proves it was used, and the studio refuses to start if not).

Rules (docs/security.md says them for users):

* Host: on a loopback binding the `Host` header must name this machine (localhost,
  127.0.0.1, [::1]; any port, so an SSH tunnel `-L 9000:localhost:8080` works). A DNS
  rebinding page (`Host: evil.example.com`) is refused.
* Origin (every request that has one, WebSocket handshakes above all): absent, or exactly
  the page's own scheme://host:port, i.e. the `Host` it connects to. `null` and every
  other origin are refused with 403 before the socket opens. An absent Origin is
  accepted: browsers always send one on WebSocket handshakes (RFC 6455 section 4.1), so a
  request without one is not a web page but a local program, which could read the files
  it would ask for anyway.
* Token: required on both the page and the WebSocket when the server binds anything other
  than loopback. It comes as `?token=` on the page (the URL `studio serve` prints); the page
  then gets it as an HttpOnly, SameSite=Strict cookie, which the browser sends on the
  WebSocket handshake (viser's client drops the query from the socket URL). Raw clients may
  send `?token=` on the socket URL too.
* Message size: at most `MAX_MESSAGE_BYTES` per WebSocket message (viser asks for 50 MB).
"""

from __future__ import annotations

import contextlib
import http
import http.cookies
import ipaddress
import logging
import re
import secrets
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlsplit

__all__ = ["MAX_MESSAGE_BYTES", "AccessPolicy", "guarded_websocket_server", "is_loopback",
           "new_token"]

log = logging.getLogger("studio.ui.origin")

MAX_MESSAGE_BYTES = 2 * 1024 * 1024
"""Largest WebSocket message a client may send [bytes]: viser's upload sends 512 KiB parts,
every other client message is a few KiB."""
_PATCH_LOCK = threading.Lock()


def is_loopback(host: str) -> bool:
    """Whether `host` (a bind address or a Host header's name) is this machine only."""
    name = host.strip().strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh access token (URL-safe, 256 bits)."""
    return secrets.token_urlsafe(32)


_HOST = re.compile(r"^(?:\[(?P<ip6>[0-9A-Fa-f:.]+)\]|(?P<name>[A-Za-z0-9.-]+))(?::\d{1,5})?$")
"""A Host header whole (RFC 9110 `uri-host [":" port]`): an IPv6 literal in brackets, or a
name or IPv4 address; nothing may follow but a port."""


def _host_name(host_header: str) -> str:
    """The name part of a Host header (`[::1]:8080` -> `::1`, `a:80` -> `a`); "" (no host)
    when the header is not a host and port whole, e.g. `[::1]evil.example.com`."""
    m = _HOST.match(host_header.strip())
    if m is None:
        return ""
    return m["ip6"] or m["name"]


@dataclass
class AccessPolicy:
    """The checks of one server. `token` None: no token (loopback binding)."""

    loopback: bool
    """The server binds loopback only (then the Host header must name this machine)."""
    token: str | None = None
    max_message_bytes: int = MAX_MESSAGE_BYTES
    installed: bool = False
    """Set when viser's server was started with these checks."""

    @classmethod
    def for_host(cls, host: str, token: str | None = None) -> AccessPolicy:
        """The policy of a server bound to `host`: a token (given or new) unless loopback."""
        loopback = is_loopback(host)
        return cls(loopback, None if loopback else (token or new_token()))

    def cookie_name(self, port: int) -> str:
        return f"dash-studio-token-{port}"

    def check(self, path: str, headers: Any, port: int) -> str | None:
        """Why a request (its path with the query, its headers) is refused; None: allowed.
        `port`: the server's own (local) port."""
        hosts = headers.get_all("Host")
        if len(hosts) != 1 or not hosts[0]:
            return "not exactly one Host header"
        host = hosts[0]
        if not _host_name(host):
            return f"Host {host[:100]!r} is not a host name and port"
        if self.loopback and not is_loopback(_host_name(host)):
            return f"Host {host!r} is not this machine (this server is for local use)"
        # Checked on every request that has one, so nothing hinges on spotting the
        # WebSocket upgrade (browsers send Origin on every WebSocket handshake).
        origins = headers.get_all("Origin")
        if len(origins) > 1:
            return "more than one Origin header"
        if origins and not _same_origin(origins[0], host):
            return (f"Origin {origins[0]!r} is not this studio's page "
                    f"(http://{host}); cross-site connections are refused")
        if self.token is not None and not self._token_ok(path, headers, port):
            return "a valid token is required: open the URL `studio serve` printed"
        return None

    def query_token(self, path: str) -> str | None:
        values = parse_qs(urlsplit(path).query).get("token")
        return values[0] if values else None

    def _token_ok(self, path: str, headers: Any, port: int) -> bool:
        assert self.token is not None
        supplied = [self.query_token(path)]
        for raw in headers.get_all("Cookie"):
            jar: http.cookies.SimpleCookie = http.cookies.SimpleCookie()
            try:
                jar.load(raw)
            except http.cookies.CookieError:
                continue
            morsel = jar.get(self.cookie_name(port))
            if morsel is not None:
                supplied.append(morsel.value)
        return any(s is not None and secrets.compare_digest(s.encode(), self.token.encode())
                   for s in supplied)

    def process_request(self, inner: Callable[..., Any] | None) -> Callable[..., Any]:
        """A websockets `process_request` doing the checks, then `inner` (viser's)."""

        def process_request(connection: Any, request: Any) -> Any:
            port = int(connection.local_address[1])
            reason = self.check(request.path, request.headers, port)
            if reason is not None:
                log.warning("refused %s %s from %s: %s",
                            "WebSocket" if request.headers.get_all("Upgrade") else "HTTP",
                            request.path.split("?")[0], connection.remote_address, reason)
                return connection.respond(http.HTTPStatus.FORBIDDEN, f"Forbidden: {reason}\n")
            response = inner(connection, request) if inner is not None else None
            if response is not None and self.token is not None and \
                    self.query_token(request.path) is not None:
                response.headers["Set-Cookie"] = (f"{self.cookie_name(port)}={self.token}; "
                                                  f"Path=/; HttpOnly; SameSite=Strict")
            return response

        return process_request


def _same_origin(origin: str, host: str) -> bool:
    """Whether `origin` is the page at `host` (scheme http or https, same host and port)."""
    parts = urlsplit(origin.strip())
    return parts.scheme in ("http", "https") and not parts.path.strip("/") and \
        parts.netloc.lower() == host.strip().lower()


@contextlib.contextmanager
def guarded_websocket_server(policy: AccessPolicy) -> Iterator[AccessPolicy]:
    """While the block constructs a `viser.ViserServer`, its websockets server gets the
    checks of `policy` and its message cap; `policy.installed` says whether it did."""
    import websockets.asyncio.server as ws_server

    original = ws_server.serve

    def serve(handler: Any, *args: Any, process_request: Any = None, **kwargs: Any) -> Any:
        kwargs["max_size"] = policy.max_message_bytes
        policy.installed = True
        return original(handler, *args, process_request=policy.process_request(
            process_request), **kwargs)

    with _PATCH_LOCK:
        ws_server.serve = serve  # type: ignore[misc,assignment]
        try:
            yield policy
        finally:
            ws_server.serve = original  # type: ignore[misc]
