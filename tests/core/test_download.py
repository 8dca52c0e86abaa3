"""The bpy-free model download core, against a real HTTP server on 127.0.0.1.

The server (``http.server`` in a thread) serves generated zips: a good model, one with a bad
checksum, a 404, a truncated body (``Content-Length`` larger than what is sent), and hostile
archives (path traversal, absolute paths, symlinks). After every failure the models folder must
hold exactly what it held before: no half-extracted model, no temporary folder.
"""
from __future__ import annotations

import io
import sys
import threading
import zipfile
from pathlib import Path

import pytest

from devtools.paths import ROOT
from tests.support.model_server import MODEL, make_model_zip, sha
from voice_anim.voice import download
from voice_anim.voice.download import DownloadCancelled, DownloadError, Progress


def listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_core_imports_without_bpy():
    import subprocess
    code = ("import sys; sys.modules['bpy'] = None; import voice_anim.voice.download as d; "
            "assert 'bpy' not in [m for m in sys.modules if sys.modules[m] is not None]")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_good_download_installs_model_with_progress(server, tmp_path):
    body = make_model_zip()
    url = server.add(f"/{MODEL}.zip", body)
    events: list[Progress] = []
    path = download.install_model(tmp_path, url, sha(body), progress=events.append)
    assert path == tmp_path / MODEL
    assert download.is_vosk_model(path)
    assert (path / "README").read_text() == "test model v1\n"
    assert download.installed_models(tmp_path) == [path]
    # no temporary folder or archive left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == [MODEL]
    stages = [e.stage for e in events]
    assert stages[0] == "download" and stages[-1] == "done"
    assert {"verify", "extract", "install"} <= set(stages)
    last_download = [e for e in events if e.stage == "download"][-1]
    assert last_download.done == last_download.total == len(body)
    assert last_download.fraction == 1.0
    assert "MB" in last_download.describe()


def test_model_at_archive_root_is_accepted(server, tmp_path):
    body = make_model_zip(top=None)
    url = server.add("/flat-model.zip", body)
    path = download.install_model(tmp_path, url, sha(body))
    assert path.name == "flat-model" and download.is_vosk_model(path)


def test_checksum_is_case_and_space_insensitive_and_optional(server, tmp_path):
    body = make_model_zip()
    url = server.add(f"/{MODEL}.zip", body)
    download.install_model(tmp_path / "a", url, "  " + sha(body).upper() + "\n")
    download.install_model(tmp_path / "b", url, None)  # no checksum: still unpacked safely
    assert download.is_vosk_model(tmp_path / "b" / MODEL)


def _install_v1(server, models: Path) -> Path:
    body = make_model_zip(marker="v1")
    path = download.install_model(models, server.add("/v1.zip", body), sha(body), name=MODEL)
    assert (path / "README").read_text() == "test model v1\n"
    return path


def test_bad_checksum_keeps_existing_model(server, tmp_path):
    existing = _install_v1(server, tmp_path)
    before = listing(tmp_path)
    body = make_model_zip(marker="v2")
    url = server.add(f"/{MODEL}.zip", body)
    with pytest.raises(DownloadError, match="checksum mismatch") as info:
        download.install_model(tmp_path, url, sha(b"something else"))
    assert url in str(info.value) and "nothing was installed" in str(info.value)
    assert listing(tmp_path) == before
    assert (existing / "README").read_text() == "test model v1\n"


def test_good_download_replaces_existing_model(server, tmp_path):
    existing = _install_v1(server, tmp_path)
    body = make_model_zip(marker="v2")
    path = download.install_model(tmp_path, server.add(f"/{MODEL}.zip", body), sha(body))
    assert path == existing
    assert (path / "README").read_text() == "test model v2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [MODEL]


def test_404_is_a_clear_error(server, tmp_path):
    url = server.url("/missing-model.zip")
    with pytest.raises(DownloadError, match="HTTP 404") as info:
        download.install_model(tmp_path, url, None)
    assert url in str(info.value) and "preferences" in str(info.value)
    assert listing(tmp_path) == []


def test_truncated_download_is_rejected(server, tmp_path):
    existing = _install_v1(server, tmp_path)
    before = listing(tmp_path)
    body = make_model_zip(marker="v2")
    url = server.add(f"/{MODEL}.zip", body, truncate=len(body) // 2)
    with pytest.raises(DownloadError, match="truncated|broke off"):
        download.install_model(tmp_path, url, None)  # even without a checksum
    assert listing(tmp_path) == before
    assert (existing / "README").read_text() == "test model v1\n"


def test_truncated_download_without_content_length_fails_the_checksum(server, tmp_path):
    body = make_model_zip()
    url = server.add(f"/{MODEL}.zip", body, truncate=len(body) // 2, length=False)
    with pytest.raises(DownloadError):
        download.install_model(tmp_path, url, sha(body))
    assert listing(tmp_path) == []


def test_unreachable_server_is_a_clear_error(tmp_path):
    with pytest.raises(DownloadError, match="cannot reach"):
        download.install_model(tmp_path, "http://127.0.0.1:9/model.zip", None, timeout=5)
    assert listing(tmp_path) == []


@pytest.mark.parametrize("evil", ["../evil.txt", f"{MODEL}/../../evil.txt", "/tmp/evil.txt",
                                  "C:/evil.txt", f"{MODEL}\\..\\..\\evil.txt"])
def test_path_traversal_is_rejected(server, tmp_path, evil):
    models = tmp_path / "models"
    body = make_model_zip(extra={evil: b"pwned"})
    url = server.add(f"/{MODEL}.zip", body)
    with pytest.raises(DownloadError, match="unsafe path"):
        download.install_model(models, url, sha(body))
    assert listing(models) == []
    assert not list(tmp_path.rglob("evil.txt"))


def test_symlink_member_is_rejected(server, tmp_path):
    body = make_model_zip(symlink="link")
    url = server.add(f"/{MODEL}.zip", body)
    with pytest.raises(DownloadError, match="symbolic link"):
        download.install_model(tmp_path, url, sha(body))
    assert listing(tmp_path) == []


def test_zip_bomb_guard(tmp_path):
    archive = tmp_path / "big.zip"
    archive.write_bytes(make_model_zip())
    with pytest.raises(DownloadError, match="unpacks to more than"):
        download.safe_extract(archive, tmp_path / "out", max_bytes=1000)


def test_not_a_zip_and_not_a_model(server, tmp_path):
    body = b"<html>a captive portal page</html>"
    with pytest.raises(DownloadError, match="not a valid zip"):
        download.install_model(tmp_path, server.add("/portal.zip", body), sha(body))
    body = make_model_zip(top=None, marker="x")
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("something/else.txt", "hello")
    body = buffer.getvalue()
    with pytest.raises(DownloadError, match="does not contain a vosk model"):
        download.install_model(tmp_path, server.add("/other.zip", body), sha(body))
    assert listing(tmp_path) == []


def test_cancel_removes_everything(server, tmp_path):
    body = make_model_zip() + b""
    url = server.add(f"/{MODEL}.zip", body)
    cancel = threading.Event()

    def progress(p: Progress):
        if p.stage == "download" and p.done > 0:
            cancel.set()

    with pytest.raises(DownloadCancelled):
        download.install_model(tmp_path, url, sha(body), progress=progress, cancel=cancel)
    assert listing(tmp_path) == []


def test_stale_temporaries_are_removed(tmp_path):
    (tmp_path / (download.TEMP_PREFIX + "abc") / "x").mkdir(parents=True)
    (tmp_path / "keep").mkdir()
    assert download.remove_stale_temporaries(tmp_path) == 1
    assert listing(tmp_path) == ["keep"]


def test_model_name_from_url():
    assert download.model_name_from_url(download.DEFAULT_MODEL_URL) == download.DEFAULT_MODEL_NAME
    assert download.model_name_from_url("http://h/x/m.zip?token=1") == "m"
    with pytest.raises(DownloadError):
        download.model_name_from_url("http://h/")
    assert len(download.DEFAULT_MODEL_SHA256) == 64
