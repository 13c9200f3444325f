"""The supervisor server's front door: an ASGI middleware that runs before FastAPI sees a
request, so that nothing is read or parsed for a request that will be refused.

In order, for every HTTP request:

1. **Host allow-list**: the ``Host`` header must name the server (loopback names by default,
   plus what ``--host`` / ``--allow-host`` gave); anything else is 421, which stops a
   DNS-rebinding page from reading the API through the victim's browser.
2. **Size**: a declared ``Content-Length`` over :data:`MAX_BODY_BYTES` is 413 before a byte of
   the body is read (and before authentication); a body without one is read only up to the
   limit.
3. **Authentication**: every ``/api/`` request needs ``Authorization: Bearer <token>`` (401
   without, 403 wrong), except reads (``GET``) when the server was started with
   ``--public-read``.  The page itself and its script and style sheet are open.  Checked
   before the body is read or parsed.
4. **Headers** on every response: a strict Content-Security-Policy (scripts and styles only
   from this server, no inline script, no framing), ``Referrer-Policy: no-referrer``,
   ``X-Content-Type-Options: nosniff``, ``X-Frame-Options: DENY``.
"""

from __future__ import annotations

import hmac
import json
import socket
from collections.abc import Iterable

__all__ = ["CSP", "LOOPBACK", "MAX_BODY_BYTES", "MIN_TOKEN_CHARS", "Guard", "host_names",
           "token_matches"]

#: the largest request body accepted (bytes); the API's bodies are a few hundred bytes
MAX_BODY_BYTES = 64 * 1024
#: tokens shorter than this are refused (a 16-character token from 64 symbols: 96 bits)
MIN_TOKEN_CHARS = 16

CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob:; "
       "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
SECURITY_HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"referrer-policy", b"no-referrer"),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"cross-origin-resource-policy", b"same-origin"),
]
LOOPBACK = ("127.0.0.1", "localhost", "::1")
#: paths served without the token: the page, its script and style sheet, the API's schema
OPEN_PATHS = frozenset({"/", "/page.js", "/page.css", "/openapi.json"})


def token_matches(given: str | bytes, token: str) -> bool:
    """Constant-time comparison of a presented token with the server's; any characters (a
    header is Latin-1 text) compare without error."""
    if isinstance(given, str):
        given = given.encode("utf-8", "surrogateescape")
    return hmac.compare_digest(given, token.encode("utf-8"))


def host_names(host: str, extra: Iterable[str] = ()) -> set[str]:
    """The ``Host`` names a server bound to ``host`` answers to: the loopback names, ``host``
    itself, ``extra``, and for a wildcard address (``0.0.0.0``, ``::``) this machine's name
    and addresses."""
    names = {*LOOPBACK, host, *extra}
    if host in ("0.0.0.0", "::", ""):
        hn = socket.gethostname()
        names |= {hn, socket.getfqdn()}
        try:
            names |= set(socket.gethostbyname_ex(hn)[2])
        except OSError:
            pass
    return {n.lower().strip("[]") for n in names if n}


def _host_of(header: bytes) -> str:
    """The name in a ``Host`` header, without its port (``[::1]:80`` -> ``::1``)."""
    h = header.decode("latin-1").strip().lower()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


class Guard:
    """ASGI middleware around the supervisor's app (see the module docstring).

    Parameters
    ----------
    app : the ASGI app
    token : the server's token (``Authorization: Bearer <token>``)
    hosts : allowed ``Host`` names (:func:`host_names`); ``None`` allows any (in-process tests)
    public_read : serve ``GET`` requests without the token (a read-only wall display)
    max_body : the request-size limit (bytes)
    """

    def __init__(self, app, *, token: str, hosts: Iterable[str] | None = None,
                 public_read: bool = False, max_body: int = MAX_BODY_BYTES):
        self.app, self.token, self.public_read = app, token, bool(public_read)
        self.hosts = None if hosts is None else {h.lower() for h in hosts}
        self.max_body = int(max_body)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                have = {k.lower() for k, _ in message.get("headers", [])}
                message["headers"] = [*message.get("headers", []),
                                      *((k, v) for k, v in SECURITY_HEADERS if k not in have)]
            await send(message)

        headers = dict(scope.get("headers") or [])
        if self.hosts is not None and _host_of(headers.get(b"host", b"")) not in self.hosts:
            return await _refuse(send_with_headers, 421, "this server does not answer to that "
                                 "Host header (start it with --allow-host NAME to add one)")
        length = headers.get(b"content-length")
        if length is not None:
            try:
                n = int(length)
            except ValueError:
                return await _refuse(send_with_headers, 400, "bad Content-Length header")
            if n > self.max_body:
                return await _refuse(send_with_headers, 413, f"request body of {n} bytes; at "
                                     f"most {self.max_body} are accepted")
        path = scope.get("path", "")
        needs_token = path not in OPEN_PATHS and not (
            self.public_read and scope.get("method") in ("GET", "HEAD"))
        if needs_token:
            auth = headers.get(b"authorization", b"")
            if not auth.startswith(b"Bearer "):
                return await _refuse(send_with_headers, 401, "this server needs its token: send "
                                     "'Authorization: Bearer <token>'",
                                     [(b"www-authenticate", b"Bearer")])
            if not token_matches(auth[7:], self.token):
                return await _refuse(send_with_headers, 403, "wrong token")
        if scope.get("method") in ("POST", "PUT", "PATCH"):
            body, more = [], True
            size = 0
            while more:
                message = await receive()
                if message["type"] == "http.disconnect":
                    return
                chunk = message.get("body", b"")
                size += len(chunk)
                if size > self.max_body:
                    return await _refuse(send_with_headers, 413, f"request body over "
                                         f"{self.max_body} bytes")
                body.append(chunk)
                more = message.get("more_body", False)
            data = b"".join(body)
            sent = False

            async def replay():
                nonlocal sent
                if not sent:
                    sent = True
                    return {"type": "http.request", "body": data, "more_body": False}
                return await receive()

            return await self.app(scope, replay, send_with_headers)
        return await self.app(scope, receive, send_with_headers)


async def _refuse(send, status: int, detail: str, headers: list | None = None) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()), *(headers or [])]})
    await send({"type": "http.response.body", "body": body})
