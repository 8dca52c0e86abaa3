"""Download, verify and unpack a speech model, without Blender.

The "Download speech model" operator is a thin shell around :func:`install_model`, which runs
the same way in a worker thread (the UI stays responsive) or synchronously (background mode,
tests, scripts). The steps, and the guarantees they give:

1. **Fetch** the archive over HTTP(S) into a private temporary folder *inside* the models folder,
   hashing it while it streams. A short read (fewer bytes than ``Content-Length``), an HTTP error
   or a cancel request aborts. Progress goes to an optional callback.
2. **Verify** the SHA-256 before anything is unpacked. A mismatch aborts.
3. **Unpack safely**: every member name is checked first (no absolute paths, no ``..``, no drive
   letters, no symlinks, bounded total size), then the archive is extracted into the temporary
   folder, and the result must look like a vosk model (``am/final.mdl`` + ``conf/model.conf``).
4. **Swap atomically**: the verified model is renamed into place (same file system, so
   ``os.rename`` is atomic); an existing model of the same name is moved aside first and only
   deleted once the new one is in place, and put back if the swap fails.

Whatever fails, the temporary folder is removed: the models folder never holds a half-extracted
model, and an existing model is kept unless the new one verified.
"""
from __future__ import annotations

import hashlib
import http.client
import os
import shutil
import stat
import tempfile
import threading
import urllib.error
import urllib.parse
import urllib.request
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Callable

from ..errors import SpeechError

# The English vosk model with grammar support (graph/HCLr.fst + Gr.fst), about 40 MB.
DEFAULT_MODEL_NAME = "vosk-model-small-en-us-0.15"
DEFAULT_MODEL_URL = f"https://alphacephei.com/vosk/models/{DEFAULT_MODEL_NAME}.zip"
# SHA-256 of that zip as published alongside download scripts for it (e.g. the numen project's
# get-model.sh). Overridable in the add-on preferences.
DEFAULT_MODEL_SHA256 = "30f26242c4eb449f948e42cb302dd7a686cb29a3423a8367f99ff41780942498"

# Files whose presence marks a folder as a vosk model.
VOSK_MODEL_MARKERS = ("am/final.mdl", "conf/model.conf")

TEMP_PREFIX = ".download-"
CHUNK_BYTES = 64 * 1024
MAX_UNPACKED_BYTES = 4 * 1024 ** 3  # a zip bomb guard; real models are far below this


class DownloadError(SpeechError):
    """The model could not be downloaded, verified or unpacked. Nothing was changed on disk."""


class DownloadCancelled(DownloadError):  # noqa: N818 - public name; a cancel is the user's choice, not an error
    """The user cancelled the download. Nothing was changed on disk."""


@dataclass
class Progress:
    """Where a download stands, passed to the progress callback."""

    stage: str  # 'download', 'verify', 'extract', 'install' or 'done'
    done: int = 0  # bytes received (download stage)
    total: int | None = None  # Content-Length, when the server sent one

    @property
    def fraction(self) -> float | None:
        if self.stage == "done":
            return 1.0
        if self.stage != "download":
            return None
        if not self.total:
            return None
        return min(1.0, self.done / self.total)

    def describe(self) -> str:
        if self.stage == "download":
            mb = self.done / 1e6
            if self.total:
                return f"Downloading {mb:.1f} / {self.total / 1e6:.1f} MB"
            return f"Downloading {mb:.1f} MB"
        return {"verify": "Verifying checksum", "extract": "Unpacking",
                "install": "Installing", "done": "Done"}.get(self.stage, self.stage)


ProgressCallback = Callable[[Progress], None]


def is_vosk_model(folder: str | os.PathLike) -> bool:
    """True when ``folder`` holds the files of a vosk model."""
    folder = Path(folder)
    return all((folder / marker).is_file() for marker in VOSK_MODEL_MARKERS)


def installed_models(models_dir: str | os.PathLike) -> list[Path]:
    """The vosk models in ``models_dir`` (sorted by name); temporary folders are ignored."""
    models_dir = Path(models_dir)
    if not models_dir.is_dir():
        return []
    return sorted(p for p in models_dir.iterdir()
                  if p.is_dir() and not p.name.startswith(".") and is_vosk_model(p))


def model_name_from_url(url: str) -> str:
    """``.../vosk-model-small-en-us-0.15.zip`` -> ``vosk-model-small-en-us-0.15``."""
    name = PurePosixPath(urllib.parse.urlparse(url).path).name
    if name.lower().endswith(".zip"):
        name = name[:-4]
    if not name or name.startswith(".") or "/" in name or "\\" in name:
        raise DownloadError(f"cannot derive a model name from the URL {url!r}; "
                            "the URL should end in <model-name>.zip")
    return name


def fetch(url: str, dest: str | os.PathLike, sha256: str | None = None,
          progress: ProgressCallback | None = None, cancel: threading.Event | None = None,
          timeout: float = 30.0) -> str:
    """Download ``url`` to ``dest``, verify ``sha256`` (hex) when given, return the digest.

    Raises :class:`DownloadError` on HTTP errors, connection problems, short reads and checksum
    mismatches, and :class:`DownloadCancelled` when ``cancel`` is set; ``dest`` is removed then.
    """
    dest = Path(dest)
    digest = hashlib.sha256()
    done = 0
    try:
        try:
            response = urllib.request.urlopen(url, timeout=timeout)
        except urllib.error.HTTPError as err:
            raise DownloadError(f"download of {url} failed: HTTP {err.code} {err.reason}. "
                                "Check the model URL in the add-on preferences") from err
        except (urllib.error.URLError, OSError, ValueError, http.client.HTTPException) as err:
            reason = getattr(err, "reason", err)
            raise DownloadError(f"cannot reach {url}: {reason}. Check the network connection "
                                "and the model URL in the add-on preferences") from err
        with response, open(dest, "wb") as out:
            length = response.headers.get("Content-Length")
            total = int(length) if length and length.isdigit() else None
            if progress:
                progress(Progress("download", 0, total))
            while True:
                if cancel is not None and cancel.is_set():
                    raise DownloadCancelled(f"download of {url} cancelled")
                try:
                    chunk = response.read(CHUNK_BYTES)
                except (OSError, ValueError, http.client.HTTPException) as err:
                    raise DownloadError(f"download of {url} broke off after {done} bytes "
                                        f"({err!r}). Try again") from err
                if not chunk:
                    break
                out.write(chunk)
                digest.update(chunk)
                done += len(chunk)
                if progress:
                    progress(Progress("download", done, total))
        if total is not None and done != total:
            raise DownloadError(f"download of {url} is truncated: got {done} of {total} bytes. "
                                "Try again")
        if progress:
            progress(Progress("verify", done, total))
        hexdigest = digest.hexdigest()
        if sha256 and hexdigest.lower() != sha256.strip().lower():
            raise DownloadError(f"checksum mismatch for {url}: expected SHA-256 {sha256.strip()}, "
                                f"got {hexdigest}. The file is damaged or not the expected model; "
                                "nothing was installed")
        return hexdigest
    except BaseException:
        dest.unlink(missing_ok=True)
        raise


def check_archive(archive: zipfile.ZipFile, max_bytes: int = MAX_UNPACKED_BYTES) -> list[zipfile.ZipInfo]:
    """Validate every member of ``archive`` before extracting; return the members.

    Rejects absolute paths, drive letters, ``..`` components, symlinks and archives whose
    unpacked size exceeds ``max_bytes``.
    """
    members = archive.infolist()
    total = 0
    for info in members:
        name = info.filename
        parts = PurePosixPath(name.replace("\\", "/")).parts
        if (name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":")
                or ".." in parts or "\x00" in name):
            raise DownloadError(f"unsafe path {name!r} in the model archive; nothing was installed")
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            raise DownloadError(f"the model archive contains a symbolic link ({name!r}); "
                                "nothing was installed")
        total += info.file_size
        if total > max_bytes:
            raise DownloadError(f"the model archive unpacks to more than {max_bytes} bytes; "
                                "nothing was installed")
    return members


def safe_extract(zip_path: str | os.PathLike, dest_dir: str | os.PathLike,
                 max_bytes: int = MAX_UNPACKED_BYTES) -> Path:
    """Extract ``zip_path`` into ``dest_dir`` after :func:`check_archive`; return ``dest_dir``.

    Every failure (not a zip, CRC or truncation errors, encrypted members, unknown compression
    methods, a member that clashes with a folder, a full disk) raises DownloadError."""
    dest_dir = Path(dest_dir)
    try:
        with zipfile.ZipFile(zip_path) as archive:
            members = check_archive(archive, max_bytes)
            root = dest_dir.resolve()
            for info in members:
                target = (dest_dir / info.filename).resolve()
                if target != root and root not in target.parents:  # belt and braces
                    raise DownloadError(f"unsafe path {info.filename!r} in the model archive")
                archive.extract(info, dest_dir)
    except DownloadError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError) as err:
        raise DownloadError(f"{zip_path} is not a valid zip archive ({err}); nothing was installed") from err
    except RuntimeError as err:  # an encrypted member (zipfile asks for a password)
        raise DownloadError(f"{zip_path}: the model archive is encrypted or unreadable ({err}); "
                            "nothing was installed") from err
    except NotImplementedError as err:  # a compression method zipfile does not know
        raise DownloadError(f"{zip_path}: the model archive uses an unsupported compression "
                            f"method ({err}); nothing was installed") from err
    except OSError as err:  # a member that clashes with a folder, a full disk, ...
        raise DownloadError(f"{zip_path}: cannot unpack the model archive into {dest_dir} "
                            f"({err.strerror or err}); nothing was installed") from err
    return dest_dir


def _model_root(extracted: Path) -> Path:
    """The model folder inside an extracted archive: the archive itself or its one top folder."""
    if is_vosk_model(extracted):
        return extracted
    entries = [p for p in extracted.iterdir() if not p.name.startswith(("__MACOSX", "."))]
    if len(entries) == 1 and entries[0].is_dir() and is_vosk_model(entries[0]):
        return entries[0]
    raise DownloadError("the archive does not contain a vosk model (expected "
                        f"{' and '.join(VOSK_MODEL_MARKERS)}); nothing was installed")


def install_model(models_dir: str | os.PathLike, url: str = DEFAULT_MODEL_URL,
                  sha256: str | None = DEFAULT_MODEL_SHA256, name: str | None = None,
                  progress: ProgressCallback | None = None,
                  cancel: threading.Event | None = None, timeout: float = 30.0) -> Path:
    """Download, verify and unpack the model at ``url`` into ``models_dir/<name>``; return it.

    ``name`` defaults to the archive's file name without ``.zip``. An existing model of that
    name is replaced only once the new one is verified and unpacked.
    """
    models_dir = Path(models_dir)
    models_dir.mkdir(parents=True, exist_ok=True)
    name = name or model_name_from_url(url)
    target = models_dir / name
    work = Path(tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=models_dir))
    try:
        archive = work / "archive.zip"
        fetch(url, archive, sha256, progress, cancel, timeout)
        if cancel is not None and cancel.is_set():
            raise DownloadCancelled(f"download of {url} cancelled")
        if progress:
            progress(Progress("extract"))
        extracted = safe_extract(archive, work / "extracted")
        archive.unlink()
        model = _model_root(extracted)
        if cancel is not None and cancel.is_set():
            raise DownloadCancelled(f"download of {url} cancelled")
        if progress:
            progress(Progress("install"))
        _swap_into_place(model, target, work / "previous")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if progress:
        progress(Progress("done"))
    return target


def _swap_into_place(new: Path, target: Path, aside: Path) -> None:
    had_previous = target.exists()
    if had_previous:
        os.rename(target, aside)
    try:
        os.rename(new, target)
    except OSError as err:
        if had_previous:
            os.rename(aside, target)
        raise DownloadError(f"cannot move the new model into {target}: {err}; "
                            "the previous model was kept") from err


def remove_stale_temporaries(models_dir: str | os.PathLike) -> int:
    """Delete temporary folders left by an interrupted run (e.g. Blender was killed)."""
    models_dir = Path(models_dir)
    if not models_dir.is_dir():
        return 0
    count = 0
    for entry in models_dir.iterdir():
        if entry.is_dir() and entry.name.startswith(TEMP_PREFIX):
            shutil.rmtree(entry, ignore_errors=True)
            count += 1
    return count
