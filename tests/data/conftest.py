"""A local HTTP server in the catalogue's URL layout, and a small catalogue of synthetic files.

``data_server`` serves ``/{repo}/{commit}/{source_path}`` from a dict of bytes on 127.0.0.1 in a
thread. It honours ``Range: bytes=N-`` (206 with ``Content-Range``; 416 past the end) unless told
to ignore ranges, and records each request's path, ``Range`` header and the bytes it sent, so
tests can tell a resumed download from a full one.
"""

import hashlib
import threading
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import urlsplit

import pytest

from jaxpose.data import Catalogue, CatalogueFile, DataGroup


@dataclass
class DataServer:
    """What the server serves (``files``: URL path -> bytes) and what it was asked for."""

    url: str
    files: dict[str, bytes] = field(default_factory=dict)
    honour_range: bool = True
    requests: list[tuple[str, str | None, int]] = field(default_factory=list)

    def serve(self, catalogue_file: CatalogueFile, body: bytes) -> None:
        self.files[urlsplit(catalogue_file.url(self.url)).path] = body


def _handler(server: DataServer):
    class Handler(BaseHTTPRequestHandler):
        def do_GET(self):
            body = server.files.get(self.path)
            wanted = self.headers.get("Range")
            if body is None:
                server.requests.append((self.path, wanted, 0))
                self.send_error(404, "Not Found")
                return
            start = 0
            if wanted and server.honour_range:
                start = int(wanted.removeprefix("bytes=").removesuffix("-"))
                if start >= len(body):
                    server.requests.append((self.path, wanted, 0))
                    self.send_error(416, "Range Not Satisfiable")
                    return
                self.send_response(206)
                self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
            else:
                self.send_response(200)
            self.send_header("Content-Length", str(len(body) - start))
            self.end_headers()
            self.wfile.write(body[start:])
            server.requests.append((self.path, wanted, len(body) - start))

        def log_message(self, *args):  # keep the test output clean
            pass

    return Handler


@pytest.fixture
def data_server():
    state = DataServer(url="")
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _handler(state))
    state.url = f"http://127.0.0.1:{httpd.server_address[1]}/mirror"
    state.files = {}
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield state
    httpd.shutdown()
    httpd.server_close()
    thread.join()


def _entry(path: str, group: str, body: bytes) -> CatalogueFile:
    return CatalogueFile(path=path, group=group, repo="someone/some-repo", commit="abc1234",
                         source_path=f"src/{path.rsplit('/', 1)[-1]}",
                         sha256=hashlib.sha256(body).hexdigest(), size=len(body))  # fmt: skip


SMALL_FILES = {
    "cmu_mocap/bvh_x/a.bvh": ("cmu", b"HIERARCHY\nROOT Hips\n" + bytes(range(256)) * 40),
    "cmu_mocap/asf_amc/b.amc": ("cmu", b":FULLY-SPECIFIED\n" + b"1\nroot 0 0 0\n" * 500),
    "middlebury_mview/ring/c.txt": ("middlebury", b"16\nview 1 2 3\n" * 100),
}


@pytest.fixture
def small_catalogue() -> tuple[Catalogue, dict[str, bytes]]:
    """Three synthetic files in two groups, and their bytes by data-root path."""
    groups = (
        DataGroup("cmu", "cmu_mocap", "test mocap", "test licence"),
        DataGroup("middlebury", "middlebury_mview", "test views", "test licence"),
    )
    files = tuple(_entry(path, group, body) for path, (group, body) in SMALL_FILES.items())
    return Catalogue(groups, files), {path: body for path, (_, body) in SMALL_FILES.items()}
