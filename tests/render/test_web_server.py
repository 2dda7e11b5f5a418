"""The player's local server: only the output folder and the bundle, no traversal, MIME types, range requests,
two clients at once."""

from __future__ import annotations

import http.client
import os
import threading
from pathlib import Path

import pytest

from choreocam.core.errors import UsageError
from choreocam.render.web_server import ViewerServer, resolve_under


@pytest.fixture
def served(tmp_path: Path):  # noqa: ANN201
    out, bundle = tmp_path / "out", tmp_path / "bundle"
    (out / "sub").mkdir(parents=True)
    bundle.mkdir()
    (out / "song.wav").write_bytes(bytes(range(256)) * 40)  # 10,240 bytes
    (out / "camera.vmd").write_bytes(b"Vocaloid Motion Data 0002")
    (out / "sub" / "viewer.json").write_text('{"fps": 30}')
    (bundle / "index.html").write_text("<!doctype html><title>player</title>")
    (bundle / "player.js").write_text("export {};")
    (tmp_path / "secret.txt").write_text("not for the page")
    os.symlink(tmp_path / "secret.txt", out / "link.txt")
    with ViewerServer(out, bundle) as server:
        yield server, tmp_path


def _get(server: ViewerServer, path: str, headers: dict[str, str] | None = None, method: str = "GET"):  # noqa: ANN202
    host, port = server.url.split("//")[1].rstrip("/").split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=10)
    conn.request(method, path, headers=headers or {})
    resp = conn.getresponse()
    body = resp.read()
    conn.close()
    return resp, body


def test_files_the_bundle_and_their_types(served):
    server, _ = served
    assert server.url.startswith("http://127.0.0.1:")
    resp, body = _get(server, "/")
    assert resp.status == 200 and b"player" in body and resp.getheader("Content-Type").startswith("text/html")
    resp, _ = _get(server, "/player/player.js")
    assert resp.status == 200 and resp.getheader("Content-Type") == "text/javascript"
    resp, body = _get(server, "/files/camera.vmd")
    assert body == b"Vocaloid Motion Data 0002" and resp.getheader("Content-Type") == "application/octet-stream"
    resp, body = _get(server, "/files/sub/viewer.json")
    assert resp.getheader("Content-Type") == "application/json" and body == b'{"fps": 30}'
    resp, body = _get(server, "/files/song.wav", method="HEAD")
    assert resp.status == 200 and resp.getheader("Content-Length") == "10240" and body == b""
    assert resp.getheader("Content-Type") == "audio/wav" and resp.getheader("Accept-Ranges") == "bytes"


@pytest.mark.parametrize("path", ["/files/../secret.txt", "/files/%2e%2e/secret.txt", "/files/sub/../../secret.txt",
                                  "/files//etc/passwd", "/files/%2Fetc%2Fpasswd", "/files/link.txt",
                                  "/files/sub%5C..%5C..%5Csecret.txt", "/files/sub", "/files/", "/files/missing.vmd",
                                  "/player/../out/camera.vmd", "/elsewhere", "/files/C:/x", "/files/a%00b"])
def test_traversal_and_missing_files_are_404(served, path):
    server, _ = served
    resp, body = _get(server, path)
    assert resp.status == 404 and b"not for the page" not in body


def test_range_requests(served):
    server, _ = served
    data = bytes(range(256)) * 40
    resp, body = _get(server, "/files/song.wav", {"Range": "bytes=100-199"})
    assert resp.status == 206 and body == data[100:200] and resp.getheader("Content-Range") == "bytes 100-199/10240"
    resp, body = _get(server, "/files/song.wav", {"Range": "bytes=10000-"})
    assert resp.status == 206 and body == data[10000:]
    resp, body = _get(server, "/files/song.wav", {"Range": "bytes=-40"})
    assert resp.status == 206 and body == data[-40:]
    resp, body = _get(server, "/files/song.wav", {"Range": "bytes=10200-999999999999"})  # clipped to the end
    assert resp.status == 206 and body == data[10200:]
    resp, _ = _get(server, "/files/song.wav", {"Range": "bytes=999999999999-"})
    assert resp.status == 416 and resp.getheader("Content-Range") == "bytes */10240"
    resp, body = _get(server, "/files/song.wav", {"Range": "bytes=0-1,5-6"})  # multi-range: the whole file
    assert resp.status == 200 and body == data
    resp, _ = _get(server, "/files/song.wav", method="POST")
    assert resp.status == 405


def test_two_viewers_at_once(served):
    server, _ = served
    results: list[bytes] = []

    def fetch() -> None:
        results.append(_get(server, "/files/song.wav")[1])

    threads = [threading.Thread(target=fetch) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=20)
    assert len(results) == 4 and all(r == bytes(range(256)) * 40 for r in results)
    with ViewerServer(served[1] / "out") as other:  # a second server, another free port, no bundle
        assert other.url != server.url
        assert _get(other, "/")[0].status == 404 and _get(other, "/files/camera.vmd")[0].status == 200


def test_bad_folders_and_ports(tmp_path):
    with pytest.raises(UsageError, match="the output folder does not exist"):
        ViewerServer(tmp_path / "nothing")
    with pytest.raises(UsageError, match="--port must be an integer"):
        ViewerServer(tmp_path, port=70000)
    assert resolve_under(tmp_path, "") is None and resolve_under(tmp_path, "/etc/passwd") is None


def test_mounts_serve_a_folder_or_one_file_by_name_and_the_manifest(tmp_path: Path) -> None:
    model_dir, other = tmp_path / "model", tmp_path / "other"
    (model_dir / "tex").mkdir(parents=True)
    other.mkdir()
    (model_dir / "m.pmx").write_bytes(b"PMX ")
    (model_dir / "tex" / "a.png").write_bytes(b"\x89PNG")
    (other / "song.mp3").write_bytes(b"ID3" + bytes(100))
    (other / "private.txt").write_text("no")
    with ViewerServer(None, None, mounts={"model": model_dir, "music": other / "song.mp3"},
                      manifest=b'{"title": "x"}') as server:
        resp, body = _get(server, "/ext/model/tex/a.png")
        assert resp.status == 200 and body == b"\x89PNG" and resp.getheader("Content-Type") == "image/png"
        assert _get(server, "/ext/music/song.mp3")[0].getheader("Content-Type") == "audio/mpeg"
        for path in ("/ext/music/private.txt", "/ext/music/", "/ext/music", "/ext/model/../other/private.txt",
                     "/ext/model/tex/../../other/song.mp3", "/ext/none/a.png", "/files/m.pmx", "/player/x.js", "/"):
            assert _get(server, path)[0].status == 404, path
        resp, body = _get(server, "/manifest.json")
        assert resp.status == 200 and body == b'{"title": "x"}'
    with ViewerServer(tmp_path, None) as server:  # no manifest given: none served
        assert _get(server, "/manifest.json")[0].status == 404


def test_bad_mounts_are_refused(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="mount name 'a/b'"):
        ViewerServer(tmp_path, mounts={"a/b": tmp_path})
    with pytest.raises(UsageError, match="missing.wav: the mounted file or folder does not exist"):
        ViewerServer(tmp_path, mounts={"music": tmp_path / "missing.wav"})
