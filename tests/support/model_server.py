"""A vosk-like model zip and a real HTTP server on 127.0.0.1 that serves it, for the download
tests of the core (``tests/core/test_download.py``) and of the add-on (``tests/blender/``).
The ``server`` fixture in ``tests/conftest.py`` yields one ``ModelServer`` per test."""
from __future__ import annotations

import hashlib
import http.server
import io
import stat
import threading
import time
import zipfile

MODEL = "vosk-model-test-0.1"


def make_model_zip(top: str | None = MODEL, marker: str = "v1", extra: dict | None = None,
                   symlink: str | None = None) -> bytes:
    """A small zip laid out like a vosk model (optionally under one top folder)."""
    prefix = f"{top}/" if top else ""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(prefix + "am/final.mdl", b"acoustic model " + marker.encode() * 2000)
        archive.writestr(prefix + "conf/model.conf", "--sample-frequency=16000\n")
        archive.writestr(prefix + "graph/HCLr.fst", b"\0" * 5000)
        archive.writestr(prefix + "README", f"test model {marker}\n")
        for name, data in (extra or {}).items():
            archive.writestr(name, data)
        if symlink:
            info = zipfile.ZipInfo(prefix + symlink)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            archive.writestr(info, "/etc/passwd")
    return buffer.getvalue()


class ModelServer:
    """``http.server`` on 127.0.0.1 in a thread; ``routes`` maps a path to a response."""

    def __init__(self):
        self.routes: dict[str, dict] = {}
        self.requests: list[str] = []
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                server.requests.append(self.path)
                route = server.routes.get(self.path)
                if route is None:
                    self.send_error(404, "Not Found")
                    return
                body = route["body"]
                sent = body[: route["truncate"]] if route.get("truncate") else body
                self.send_response(200)
                self.send_header("Content-Type", "application/zip")
                if route.get("length", True):
                    self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                delay = route.get("delay", 0.0)
                step = 16 * 1024 if delay else len(sent)
                for start in range(0, len(sent), max(1, step)):
                    try:
                        self.wfile.write(sent[start:start + step])
                        self.wfile.flush()
                    except OSError:  # the client went away (cancelled download)
                        return
                    if delay:
                        time.sleep(delay)
                self.wfile.flush()
                if route.get("truncate"):
                    self.close_connection = True

            def log_message(self, *args):
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,), daemon=True)
        self.thread.start()

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}{path}"

    def add(self, path: str, body: bytes, **options) -> str:
        self.routes[path] = {"body": body, **options}
        return self.url(path)

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()
