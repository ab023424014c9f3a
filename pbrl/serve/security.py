"""Who may talk to ``pbrl serve`` and how much they may send.

- **Bind address.** Loopback (``127.0.0.1``, ``::1``, ``localhost``) by default. Any other ``host``
  needs ``allow_remote=true`` and then always a token: ``token=`` or one generated at start and
  printed with the URL. :func:`access_token` decides this before anything is built.
- **Token.** With a token, every request must carry it: ``Authorization: Bearer <token>``, or
  ``?token=<token>`` in the URL (the printed link), after which the page gets it as an HttpOnly,
  SameSite=Strict cookie for its own requests. No token → 401, a wrong one → 403
  (:class:`TokenMiddleware`, constant-time comparison).
- **Host header.** Starlette's ``TrustedHostMiddleware`` with the names the server is reached by
  (:func:`trusted_hosts`), so a DNS-rebinding page (``Host: evil.example``) gets 400 even on loopback.
- **Body size.** A request body over ``max_body_bytes`` gets 413 before it is read in full
  (:class:`BodySizeLimitMiddleware`: by ``Content-Length``, and by counting a chunked body).
"""

from __future__ import annotations

import ipaddress
import json
import secrets
from http.cookies import SimpleCookie
from urllib.parse import parse_qs

from starlette.exceptions import HTTPException

LOOPBACK_NAMES = ("localhost",)
COOKIE = "pbrl_token"


class ServeConfigError(ValueError):
    """A serve config that would expose the server or cannot work (checked before anything starts)."""


def is_loopback(host: str) -> bool:
    host = str(host).strip().strip("[]")
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def access_token(host: str, allow_remote: bool, token: str | None) -> str | None:
    """The token every request must carry (None: none needed, loopback without a token set).

    A non-loopback ``host`` without ``allow_remote`` is refused; with it, a token is required and
    generated when ``token`` is not given.
    """
    if token is not None:
        token = str(token)
        if len(token) < 16:
            raise ServeConfigError("token must be at least 16 characters (or leave it null to have one generated)")
    if is_loopback(host):
        return token
    if not allow_remote:
        raise ServeConfigError(
            f"host={host} would serve to other machines without authentication; "
            "pass allow_remote=true (a token is then required and generated), "
            "or use host=127.0.0.1 (with an SSH tunnel for remote use)"
        )
    return token or secrets.token_urlsafe(24)


def trusted_hosts(host: str, extra=()) -> list[str]:
    """Host header values accepted: the loopback names, the bind address (for a wildcard bind: this
    machine's host name, FQDN and addresses), and ``extra`` names (``trusted_hosts=[...]``)."""
    names = ["localhost", "127.0.0.1", "::1", "[::1]"]

    def add(name: str) -> None:
        name = str(name).strip()
        if name and name not in names:
            names.append(name)
            if ":" in name and not name.startswith("["):
                names.append(f"[{name}]")  # IPv6 literals arrive in brackets

    h = str(host).strip()
    if h in ("0.0.0.0", "::", ""):
        for name in local_names():
            add(name)
    else:
        add(h)
    for e in extra or ():
        add(e)
    return names


def local_names() -> list[str]:
    """This machine's host name, FQDN and addresses: what a wildcard bind is reached by. The outgoing
    addresses come from connecting a UDP socket (no packet is sent) towards documentation-range
    addresses, so they are found even when the host name does not resolve to them."""
    import socket

    names: list[str] = []
    for name in (socket.gethostname(), socket.getfqdn()):
        names.append(name)
        try:
            names += [info[4][0] for info in socket.getaddrinfo(name, None)]
        except OSError:
            pass
    for family, probe in ((socket.AF_INET, "192.0.2.1"), (socket.AF_INET6, "2001:db8::1")):
        try:
            with socket.socket(family, socket.SOCK_DGRAM) as s:
                s.connect((probe, 9))
                names.append(s.getsockname()[0])
        except OSError:
            pass
    return list(dict.fromkeys(n for n in names if n))


async def _send_json(send, status: int, detail: str, headers: list | None = None) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *(headers or []),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class TokenMiddleware:
    """Every HTTP request must carry ``token`` (header, cookie, or ``?token=`` which then sets the cookie)."""

    def __init__(self, app, token: str):
        self.app = app
        self.token = token

    def _matches(self, value: str | None) -> bool:
        return value is not None and secrets.compare_digest(value.encode(), self.token.encode())

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        given = []
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            given.append(auth[7:].strip())
        if "cookie" in headers:
            cookie = SimpleCookie()
            try:
                cookie.load(headers["cookie"])
            except Exception:  # noqa: BLE001 - a malformed cookie header is no token
                cookie = SimpleCookie()
            if COOKIE in cookie:
                given.append(cookie[COOKIE].value)
        from_query = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token", [])
        given += from_query[:1]
        if not given:
            return await _send_json(
                send,
                401,
                "this server needs its access token: open the URL printed at start "
                "(…/?token=…) or send 'Authorization: Bearer <token>'",
                [(b"www-authenticate", b"Bearer")],
            )
        if not any(self._matches(g) for g in given):
            return await _send_json(send, 403, "wrong access token")
        if not (from_query and self._matches(from_query[0])):
            return await self.app(scope, receive, send)

        async def send_with_cookie(message):  # the printed link: hand the page its cookie
            if message["type"] == "http.response.start":
                value = f"{COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                message = {**message, "headers": [*message.get("headers", []), (b"set-cookie", value.encode())]}
            await send(message)

        return await self.app(scope, receive, send_with_cookie)


class BodySizeLimitMiddleware:
    """413 for a request body over ``max_bytes``, by ``Content-Length`` or while a chunked body streams in."""

    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = int(max_bytes)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        detail = f"request body too large: at most {self.max_bytes} bytes"
        for k, v in scope.get("headers", []):
            if k.lower() == b"content-length":
                try:
                    too_big = int(v) > self.max_bytes
                except ValueError:
                    return await _send_json(send, 400, "bad Content-Length header")
                if too_big:
                    return await _send_json(send, 413, detail)
        seen = 0

        async def limited_receive():
            # a chunked body (no Content-Length) is counted as it arrives; the app's handler turns
            # the HTTPException into the 413 response before the rest is read
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise HTTPException(413, detail)
            return message

        await self.app(scope, limited_receive, send)
