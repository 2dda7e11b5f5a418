"""A local, read-only HTTP server for the browser player: one output folder and the player's bundle, nothing else.

URLs: ``/files/<path>`` serves ``<path>`` under the output folder, ``/player/<path>`` under the bundle folder,
``/ext/<name>/<path>`` under an extra mount (a folder, or one file by its name: a user's model folder with its
textures, a song kept elsewhere), ``/manifest.json`` the page's manifest (given as bytes), and ``/`` the bundle's
``index.html``. The server binds 127.0.0.1 only (a free port unless one is asked for), answers
``GET`` and ``HEAD``, and handles one ``bytes=`` range per request (the song is sought by range requests; ``206``
with ``Content-Range``, ``416`` for a range past the end; a multi-range request gets the whole file, as RFC 9110
allows). A path is refused with ``404`` when any of its segments is ``..`` or empty, when it holds a backslash, a
NUL or a drive letter, or when the resolved file (symlinks followed) lies outside its folder; directories are not
listed. Requests are served on threads, so two viewers can watch at once.
"""

from __future__ import annotations

import mimetypes
import re
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlsplit

from choreocam.core.errors import UsageError

__all__ = ["MIME_TYPES", "ViewerServer", "resolve_under"]

#: Types of the files a player loads that ``mimetypes`` may not know (MMD formats, audio, wasm, textures).
MIME_TYPES = {
    ".vmd": "application/octet-stream", ".pmx": "application/octet-stream", ".pmd": "application/octet-stream",
    ".bpmx": "application/octet-stream", ".wasm": "application/wasm", ".js": "text/javascript",
    ".mjs": "text/javascript", ".json": "application/json", ".html": "text/html; charset=utf-8",
    ".css": "text/css", ".mp3": "audio/mpeg", ".wav": "audio/wav", ".ogg": "audio/ogg", ".flac": "audio/flac",
    ".m4a": "audio/mp4", ".mp4": "video/mp4", ".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
    ".bmp": "image/bmp", ".tga": "image/x-tga", ".dds": "image/vnd-ms.dds", ".spa": "image/bmp",
    ".sph": "image/bmp", ".gif": "image/gif", ".webp": "image/webp", ".txt": "text/plain; charset=utf-8",
}
_CHUNK = 1 << 16
_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")


def resolve_under(root: Path, relative: str) -> Path | None:
    """The file ``relative`` (a URL path, already percent-decoded, ``/``-separated) under ``root``, or None when
    the path is unsafe (module docstring) or names no regular file there."""
    if not relative or "\\" in relative or "\0" in relative or relative.startswith("/"):
        return None
    parts = relative.split("/")
    if any(p in ("", ".", "..") for p in parts) or re.match(r"^[A-Za-z]:", parts[0]):
        return None
    base = root.resolve()
    try:
        target = (base / Path(*parts)).resolve(strict=True)
    except (OSError, RuntimeError):  # missing, or a symlink loop
        return None
    if not target.is_relative_to(base) or not target.is_file():
        return None
    return target


def _mime(path: Path) -> str:
    suffix = path.suffix.lower()
    return MIME_TYPES.get(suffix) or mimetypes.guess_type(path.name)[0] or "application/octet-stream"


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    server_version = "choreocam-view"
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
        if self.server.log is not None:
            self.server.log(format % args)

    def _fail(self, status: HTTPStatus, extra: dict[str, str] | None = None) -> None:
        body = f"{status.value} {status.phrase}\n".encode()
        self.send_response(status)
        for k, v in {"Content-Type": "text/plain; charset=utf-8", "Content-Length": str(len(body)),
                     **(extra or {})}.items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _target(self) -> Path | None:
        path = unquote(urlsplit(self.path).path)
        if path in ("/", "/index.html"):
            return None if self.server.bundle is None else resolve_under(self.server.bundle, "index.html")
        for prefix, root in (("/files/", self.server.root), ("/player/", self.server.bundle)):
            if path.startswith(prefix) and root is not None:
                return resolve_under(root, path[len(prefix):])
        if path.startswith("/ext/"):
            name, _, rest = path[len("/ext/"):].partition("/")
            mount = self.server.mounts.get(name)
            if mount is None:
                return None
            if mount.is_file():  # one file, by its own name only
                return resolve_under(mount.parent, rest) if rest == mount.name else None
            return resolve_under(mount, rest)
        return None

    def _send_bytes(self, body: bytes, content_type: str) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-cache")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def do_HEAD(self) -> None:  # noqa: N802 - http.server's name
        self.do_GET()

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        if self.server.manifest is not None and urlsplit(self.path).path == "/manifest.json":
            self._send_bytes(self.server.manifest, "application/json")
            return
        target = self._target()
        if target is None:
            self._fail(HTTPStatus.NOT_FOUND)
            return
        size = target.stat().st_size
        start, end, status = 0, size - 1, HTTPStatus.OK
        header = self.headers.get("Range")
        if header is not None:
            m = _RANGE.match(header.strip())
            if m is not None and (m.group(1) or m.group(2)):
                a, b = m.group(1), m.group(2)
                if a:
                    start, end = int(a), min(int(b), size - 1) if b else size - 1
                else:  # the last b bytes
                    start = max(size - int(b), 0)
                if start >= size or start > end:
                    self._fail(HTTPStatus.REQUESTED_RANGE_NOT_SATISFIABLE, {"Content-Range": f"bytes */{size}"})
                    return
                status = HTTPStatus.PARTIAL_CONTENT
        length = max(end - start + 1, 0)
        self.send_response(status)
        self.send_header("Content-Type", _mime(target))
        self.send_header("Content-Length", str(length))
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("Cache-Control", "no-cache")
        if status == HTTPStatus.PARTIAL_CONTENT:
            self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
        self.end_headers()
        if self.command == "HEAD" or length == 0:
            return
        with target.open("rb") as f:
            f.seek(start)
            left = length
            while left > 0:  # a loop over chunks of the file
                chunk = f.read(min(_CHUNK, left))
                if not chunk:
                    break
                self.wfile.write(chunk)
                left -= len(chunk)

    def do_POST(self) -> None:  # noqa: N802 - http.server's name
        self._fail(HTTPStatus.METHOD_NOT_ALLOWED, {"Allow": "GET, HEAD"})

    do_PUT = do_DELETE = do_PATCH = do_POST  # noqa: N815


class _Server(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, root: Path | None, bundle: Path | None, port: int, log: Any, mounts: dict[str, Path],
                 manifest: bytes | None) -> None:
        self.root, self.bundle, self.log, self.mounts, self.manifest = root, bundle, log, mounts, manifest
        super().__init__(("127.0.0.1", port), _Handler)


class ViewerServer:
    """Serve ``root`` (an output folder) and ``bundle`` (the player's files) on 127.0.0.1 (module docstring).

    Args:
        root: the folder whose files the page may load, or None (no ``/files/``).
        bundle: the player's folder (``index.html`` and its scripts), or None (no ``/player/``).
        port: the port (0: a free one).
        log: called with one line per request, or None (quiet).
        mounts: extra folders or single files, by a name of letters, digits, ``_`` and ``-`` (``/ext/<name>/``).
        manifest: the bytes served as ``/manifest.json`` (JSON), or None.

    Raises:
        UsageError: a folder or mounted file that does not exist, a bad mount name, or a port that cannot be bound.
    """

    def __init__(self, root: Path | None, bundle: Path | None = None, *, port: int = 0, log: Any = None,
                 mounts: dict[str, Path] | None = None, manifest: bytes | None = None) -> None:
        for name, folder in (("output folder", root), ("player bundle", bundle)):
            if folder is not None and not Path(folder).is_dir():
                raise UsageError(f"{folder}: the {name} does not exist or is not a folder")
        mounted: dict[str, Path] = {}
        for key, where in (mounts or {}).items():
            if not re.fullmatch(r"[A-Za-z0-9_-]+", str(key)):
                raise UsageError(f"mount name {key!r}: expected letters, digits, '_' or '-'")
            if not Path(where).exists():
                raise UsageError(f"{where}: the mounted file or folder does not exist")
            mounted[str(key)] = Path(where).resolve()
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise UsageError(f"--port must be an integer in 0..65535, got {port!r}")
        try:
            self._server = _Server(None if root is None else Path(root), None if bundle is None else Path(bundle),
                                   port, log, mounted, manifest)
        except OSError as err:
            raise UsageError(f"cannot listen on 127.0.0.1:{port}: {err.strerror or err}") from None
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        """``http://127.0.0.1:PORT/``."""
        return f"http://127.0.0.1:{self._server.server_address[1]}/"

    def start(self) -> ViewerServer:
        """Serve on a background thread; returns self."""
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.05},
                                        name="choreocam-view", daemon=True)
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        """Serve on this thread until :meth:`close` (from another thread) or KeyboardInterrupt."""
        self._server.serve_forever()

    def close(self) -> None:
        """Stop serving and release the port."""
        self._server.shutdown()
        self._server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> ViewerServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
