"""The editor's local web server: the page, one item at a time, its image on demand, segmentation and saves.

Why a server rather than a self-contained page: a page alone would have to embed every image (a large dataset
would not open) and could only hand its work back as a download to import; a small server on 127.0.0.1 loads
each image when it is shown, writes every save atomically at once and can refuse a stale save (revision numbers)
while the page keeps its work. It uses only the standard library (``http.server``).

Security: it listens on 127.0.0.1 only; every request must carry the session's random token (the page's address
has it; API calls send it in ``X-Annotate-Token``) and a Host header naming 127.0.0.1 or localhost (against DNS
rebinding); images are looked up by item key, never by a path from the page; the page is served with a
Content-Security-Policy that allows only its own nonce'd script and style and calls back to this server.
"""

from __future__ import annotations

import hmac
import json
import logging
import secrets
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

from amateur_drawings.annotate.records import AnnotateError, StaleSaveError
from amateur_drawings.errors import AmateurDrawingsError

logger = logging.getLogger(__name__)

PAGE_FILE = Path(__file__).with_name("editor.html")
TOKEN_HEADER = "X-Annotate-Token"
#: The largest request body accepted (a save of a 100-megapixel image's masks stays well under it).
MAX_BODY_BYTES = 256 * 1024 * 1024


def _csp(nonce: str) -> str:
    return (f"default-src 'none'; script-src 'nonce-{nonce}'; style-src 'nonce-{nonce}'; img-src blob: data:; "
            f"connect-src 'self'; base-uri 'none'; form-action 'none'")


def render_page(token: str, nonce: str, title: str) -> bytes:
    """The editor page with this session's token and nonce; ``title`` is escaped (it may come from file names)."""
    config = json.dumps({"token": token, "title": title})
    # Inside a <script> element only "</" can end it early; JSON escapes keep the value intact.
    config = config.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    html = PAGE_FILE.read_text(encoding="utf-8")
    html = html.replace("__CSP__", _csp(nonce)).replace("__NONCE__", nonce).replace("__CONFIG__", config)
    return html.encode("utf-8")


class EditorServer:
    """Serve ``source`` (a :class:`~amateur_drawings.annotate.sources.CocoSource` or ``CharacterSource``) on
    ``127.0.0.1:port`` (0: a free port). :attr:`url` is the address to open, token included."""

    def __init__(self, source, port: int = 0, host: str = "127.0.0.1"):
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise AnnotateError(f"annotate: the editor only listens on this machine (127.0.0.1), not {host!r}")
        self.source = source
        self.token = secrets.token_urlsafe(24)
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise AnnotateError(f"annotate: --port {port} is not a port number (0..65535; 0: any free one)")
        handler = type("Handler", (_Handler,), {"editor": self})
        try:
            self.httpd = ThreadingHTTPServer((host, port), handler)
        except OSError as error:  # in use, or a port below 1024 without the right
            raise AnnotateError(f"annotate: cannot listen on {host}:{port}: {error.strerror or error} (give another "
                                f"--port, or 0 for any free one)") from None
        self.httpd.daemon_threads = True
        self.port = int(self.httpd.server_address[1])
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/?token={self.token}"

    def title(self) -> str:
        if getattr(self.source, "kind", "") == "character":
            return f"character {self.source.folder.name}"
        return f"{self.source.source_path.name} -> {self.source.out_path.name}"

    def serve_forever(self) -> None:
        self.httpd.serve_forever()

    def start(self) -> "EditorServer":
        """Serve in a background thread (tests, notebooks); :meth:`stop` ends it."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> "EditorServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class _BadRequest(AnnotateError):
    """A request this server cannot read (answered 400, not 500)."""


class _Handler(BaseHTTPRequestHandler):
    editor: EditorServer
    server_version = "amateur-drawings-annotate"

    def log_message(self, format: str, *args) -> None:  # noqa: A002 (the base class's name)
        logger.debug("%s " + format, self.address_string(), *args)

    # --- checks --------------------------------------------------------------------------------------------
    def _host_ok(self) -> bool:
        host = (self.headers.get("Host") or "").rsplit(":", 1)
        return host[0] in ("127.0.0.1", "localhost", "[::1]") and (len(host) == 1 or host[1] == str(self.editor.port))

    def _token_ok(self, query: dict) -> bool:
        given = self.headers.get(TOKEN_HEADER) or (query.get("token") or [""])[0]
        return hmac.compare_digest(given.encode("utf-8", "replace"), self.editor.token.encode("utf-8"))

    # --- responses -----------------------------------------------------------------------------------------
    def _send(self, status: int, body: bytes, content_type: str, extra: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        for key, value in (extra or {}).items():
            self.send_header(key, value)
        self.end_headers()
        self.wfile.write(body)

    def _json(self, status: int, value: object) -> None:
        self._send(status, json.dumps(value, allow_nan=False).encode("utf-8"), "application/json")

    def _error(self, status: int, message: str) -> None:
        self._json(status, {"error": message})

    def _body(self) -> dict:
        text = (self.headers.get("Content-Length") or "0").strip()
        length = int(text) if text.isascii() and text.isdigit() else -1
        if length <= 0 or length > MAX_BODY_BYTES:
            raise _BadRequest(f"Content-Length {text[:40]!r}: expected a request body of 1 to {MAX_BODY_BYTES} bytes")
        try:
            value = json.loads(self.rfile.read(length))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
            raise _BadRequest(f"request body is not JSON: {str(error)[:200]}") from None
        if not isinstance(value, dict):
            raise AnnotateError("request body must be a JSON object")
        return value

    def _handle(self, method: str) -> None:
        parts = urlsplit(self.path)
        query = parse_qs(parts.query)
        if not self._host_ok():
            return self._error(HTTPStatus.FORBIDDEN, "this editor answers only to 127.0.0.1 / localhost")
        if not self._token_ok(query):
            return self._error(HTTPStatus.FORBIDDEN, "missing or wrong session token: open the address the "
                                                     "annotate command printed")
        source = self.editor.source
        try:
            if method == "GET" and parts.path == "/":
                nonce = secrets.token_urlsafe(16)
                return self._send(HTTPStatus.OK, render_page(self.editor.token, nonce, self.editor.title()),
                                  "text/html; charset=utf-8", {"Content-Security-Policy": _csp(nonce)})
            key = (query.get("key") or [""])[0]
            if method == "GET" and parts.path == "/api/items":
                with source.lock:
                    return self._json(HTTPStatus.OK, {"kind": source.kind, "title": self.editor.title(),
                                                      "items": source.items()})
            if method == "GET" and parts.path == "/api/item":
                with source.lock:
                    return self._json(HTTPStatus.OK, source.item(key))
            if method == "GET" and parts.path == "/api/image":
                with source.lock:
                    body, content_type = source.image_bytes(key)
                return self._send(HTTPStatus.OK, body, content_type)
            if method == "POST" and parts.path == "/api/segment":
                request = self._body()
                with source.lock:
                    return self._json(HTTPStatus.OK, {"mask": source.segment(str(request.get("key")),
                                                                             request.get("bbox"))})
            if method == "POST" and parts.path == "/api/save":
                request = self._body()
                with source.lock:
                    return self._json(HTTPStatus.OK, source.save(str(request.get("key")), request.get("revision"),
                                                                 request.get("figures")))
            return self._error(HTTPStatus.NOT_FOUND, f"no such address: {method} {parts.path}")
        except StaleSaveError as error:
            return self._error(HTTPStatus.CONFLICT, str(error))
        except _BadRequest as error:
            return self._error(HTTPStatus.BAD_REQUEST, str(error))
        except AmateurDrawingsError as error:
            return self._error(HTTPStatus.UNPROCESSABLE_ENTITY, str(error))
        except Exception as error:  # the page must hear of it; the server keeps serving the other images
            logger.exception("annotate: %s %s failed", method, parts.path)
            return self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"{type(error).__name__}: {error}")

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        self._handle("GET")

    def do_POST(self) -> None:  # noqa: N802
        self._handle("POST")
