"""Audio in: WAV files as 16 kHz mono int16, and the sources a :class:`~.listener.Listener` reads.

:class:`MicrophoneSource` (sounddevice / PortAudio) and :class:`WavFileSource` (a file played
like a microphone) share one interface: ``start()``, ``stop()``, ``read(timeout)`` -> int16
bytes or None, and the ``level``, ``warning`` and ``finished`` fields.
"""
from __future__ import annotations

import os
import queue
import struct
import time
import wave

import numpy as np

from ..errors import DependencyMissing, SpeechError
from ..limits import MAX_SAMPLE_RATE, MAX_WAV_SECONDS, MIN_SAMPLE_RATE, check
from .segmenter import SAMPLE_RATE


def resample(samples: np.ndarray, src_rate: int, dst_rate: int = SAMPLE_RATE) -> np.ndarray:
    """Band-limited resampling with numpy only (windowed-sinc low-pass, then interpolation)."""
    x = samples.astype(np.float64)
    if src_rate == dst_rate or len(x) == 0:
        return x
    if dst_rate < src_rate:
        cutoff = 0.45 * dst_rate / src_rate          # cycles per input sample
        taps = np.arange(-48, 49)
        kernel = 2 * cutoff * np.sinc(2 * cutoff * taps) * np.hamming(len(taps))
        x = np.convolve(x, kernel / kernel.sum(), mode="same")
    n_out = int(round(len(x) * dst_rate / src_rate))
    return np.interp(np.arange(n_out) * (src_rate / dst_rate), np.arange(len(x)), x)


def read_wav(path: str | os.PathLike) -> np.ndarray:
    """A WAV file as 16 kHz mono int16 (channels averaged, resampled when needed).

    The header is checked before any sample is read: the sample rate within
    MIN_SAMPLE_RATE..MAX_SAMPLE_RATE, the duration within MAX_WAV_SECONDS (frames counted from
    the header and the file size, so an inflated count allocates nothing). 16 kHz mono 16-bit
    files are read in chunks straight into the int16 result (2 bytes per sample); other formats
    go through float64 for mixing and resampling. Data truncated mid-frame is read up to the
    last whole frame. Every problem raises SpeechError naming the file."""
    try:
        with wave.open(str(path), "rb") as w:
            rate, width, channels = w.getframerate(), w.getsampwidth(), w.getnchannels()
            frames = _frames_available(path, w.getnframes(), width * channels)
            _check_format(path, rate, width, frames)
            if (rate, width, channels) == (SAMPLE_RATE, 2, 1):
                return _read_int16(w, frames)
            raw = w.readframes(frames)
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError) as err:
        kind = "is a folder, not a WAV file" if isinstance(err, IsADirectoryError) else "no such WAV file"
        raise SpeechError(f"{path}: {kind}") from err
    except OSError as err:
        raise SpeechError(f"{path}: cannot read the file ({err.strerror or err})") from err
    except (wave.Error, EOFError, ValueError, OverflowError, RuntimeError, struct.error) as err:
        raise SpeechError(f"{path}: not a readable PCM WAV file ({err}); convert it with "
                          f"`sox {path} -r 16000 -c 1 -b 16 out.wav`") from err
    raw = raw[:len(raw) // (width * channels) * (width * channels)]
    if width == 2:
        data = np.frombuffer(raw, "<i2").astype(np.float64)
    elif width == 1:
        data = (np.frombuffer(raw, np.uint8).astype(np.float64) - 128.0) * 256.0
    else:
        data = np.frombuffer(raw, "<i4").astype(np.float64) / 65536.0
    del raw
    if channels > 1:
        data = data.reshape(-1, channels).mean(axis=1)
    data = resample(data, rate, SAMPLE_RATE)
    return np.clip(np.round(data), -32768, 32767).astype(np.int16)


def _frames_available(path, declared: int, frame_bytes: int) -> int:
    """The declared frame count, capped by what the file's size can hold."""
    try:
        size = os.path.getsize(path)
    except OSError:
        return declared
    return max(0, min(declared, size // max(1, frame_bytes)))


def _check_format(path, rate: int, width: int, frames: int) -> None:
    """SpeechError for an unsupported sample width, a sample rate or duration out of bounds."""
    if width not in (1, 2, 4):
        raise SpeechError(f"{path}: {8 * width}-bit WAV is not supported; use 16-bit PCM")
    check(f"{path}: sample rate (Hz)", rate, MAX_SAMPLE_RATE, SpeechError, lo=MIN_SAMPLE_RATE,
          hint=f"convert it with `sox {path} -r 16000 -c 1 -b 16 out.wav`")
    check(f"{path}: duration (s)", frames / rate, MAX_WAV_SECONDS, SpeechError,
          hint="cut the recording into shorter files")


def _read_int16(w: wave.Wave_read, frames: int) -> np.ndarray:
    """``frames`` 16-bit mono frames of ``w``, read in chunks into one int16 array (fewer when
    the data is truncated)."""
    out = np.empty(frames, np.int16)
    got, step = 0, 1 << 20
    while got < frames:
        raw = w.readframes(min(step, frames - got))
        n = len(raw) // 2
        if n == 0:
            break
        out[got:got + n] = np.frombuffer(raw[:2 * n], "<i2")
        got += n
    return out[:got] if got < frames else out


def wav_problem(path: str | os.PathLike) -> str:
    """Why ``path`` cannot be read by :func:`read_wav` ("" when it can); reads the samples."""
    try:
        samples = read_wav(path)
    except SpeechError as err:
        return str(err)
    return "" if len(samples) else f"{path}: holds no samples"


def _rms(pcm: bytes) -> float:
    x = np.frombuffer(pcm, np.int16).astype(np.float64)
    return float(np.sqrt((x ** 2).mean()) / 32768.0) if len(x) else 0.0


class WavFileSource:
    """A WAV file that behaves like a microphone (for tests, benchmarks and headless runs).

    ``realtime=True`` paces chunks at the audio rate, so latency can be measured through a
    :class:`Listener`; ``start_wall`` is the monotonic time of audio sample 0.
    """

    def __init__(self, path: str | os.PathLike, realtime: bool = False, chunk_ms: int = 20,
                 tail_silence: float = 0.5):
        samples = read_wav(path)
        self.samples = np.concatenate([samples, np.zeros(int(tail_silence * SAMPLE_RATE), np.int16)])
        self.path = str(path)
        self.realtime = realtime
        self.chunk = max(1, int(SAMPLE_RATE * chunk_ms / 1000))
        self.level = 0.0
        self.warning = ""
        self.finished = False
        self.start_wall = 0.0
        self._pos = 0
        self._running = False

    def start(self) -> None:
        """Start delivering audio (from the beginning of the file / the device)."""
        self._pos = 0
        self.finished = False
        self._running = True
        self.start_wall = time.monotonic()

    def stop(self) -> None:
        """Stop delivering audio."""
        self._running = False

    def read(self, timeout: float = 0.1) -> bytes | None:
        """The next chunk of 16 kHz mono int16 bytes, or None when none came within ``timeout``."""
        if not self._running or self._pos >= len(self.samples):
            self.finished = self._pos >= len(self.samples)
            if not self._running or self.finished:
                time.sleep(min(timeout, 0.01))
            return None
        if self.realtime:
            due = self.start_wall + (self._pos + self.chunk) / SAMPLE_RATE
            wait = due - time.monotonic()
            if wait > timeout:
                time.sleep(timeout)
                return None
            if wait > 0:
                time.sleep(wait)
        pcm = self.samples[self._pos:self._pos + self.chunk].tobytes()
        self._pos += self.chunk
        self.level = _rms(pcm)
        return pcm


def _sounddevice():
    try:
        import sounddevice  # optional: needs PortAudio, loaded only for the microphone
    except OSError as err:  # the module imports, but PortAudio's shared library is missing
        raise DependencyMissing("PortAudio is not available, so the microphone cannot be used "
                                "(on Linux install libportaudio2); typed commands still work. "
                                f"Details: {err}") from err
    except ImportError as err:
        raise DependencyMissing("sounddevice is not installed (pip install sounddevice); typed "
                                "commands still work") from err
    return sounddevice


_DEVICE_ERROR: list[str] = [""]


def list_input_devices() -> list[tuple[str, str]]:
    """(id, label) of every input device, for the preferences enum.

    Returns [] when PortAudio is missing or no input device exists; the reason is then in
    :func:`input_devices_error`.
    """
    _DEVICE_ERROR[0] = ""
    try:
        sd = _sounddevice()
        devices = sd.query_devices()
    except DependencyMissing as err:
        _DEVICE_ERROR[0] = str(err)
        return []
    except Exception as err:  # noqa: BLE001 - PortAudio errors are plain exceptions
        _DEVICE_ERROR[0] = f"cannot list audio devices: {err}"
        return []
    out = [(str(i), f"{d['name']} ({int(d['max_input_channels'])} ch)")
           for i, d in enumerate(devices) if d.get("max_input_channels", 0) > 0]
    if not out:
        _DEVICE_ERROR[0] = "no audio input device found (no microphone connected?)"
    return out


def input_devices_error() -> str:
    """Why the last :func:`list_input_devices` call returned nothing ("" if it did not)."""
    return _DEVICE_ERROR[0]


class MicrophoneSource:
    """The microphone: a sounddevice RawInputStream, 16 kHz mono int16.

    The PortAudio callback only puts bytes on a queue (it must never block); ``read()`` runs in
    the Listener thread. After 2 s of pure digital zeros ``warning`` says why (macOS without
    microphone permission records silence).
    """

    ZERO_WARNING = ("the microphone delivers pure silence: grant Blender microphone access "
                    "(macOS: System Settings > Privacy & Security > Microphone) or pick another "
                    "input device")

    #: ms of audio per PortAudio block: the end of an utterance is seen at most this late
    #: (the WAV source's pacing is the same, so the latency benchmark measures what a
    #: microphone user gets)
    BLOCK_MS = 20
    #: s of audio the queue holds while the listener is busy (warm-up, a long decode)
    QUEUE_SECONDS = 20

    def __init__(self, device: int | str | None = None):
        self.sd = _sounddevice()
        self.device = int(device) if isinstance(device, str) and device.isdigit() else device
        self.blocksize = SAMPLE_RATE * self.BLOCK_MS // 1000
        self.queue: queue.Queue[bytes] = queue.Queue(maxsize=self.QUEUE_SECONDS * 1000 // self.BLOCK_MS)
        self.level = 0.0
        self.warning = ""
        self.finished = False
        self.overflows = 0
        self._zero_samples = 0
        self.stream = None

    def _callback(self, indata, frames, time_info, status) -> None:  # PortAudio thread
        try:
            self.queue.put_nowait(bytes(indata))
        except queue.Full:
            self.overflows += 1

    def start(self) -> None:
        """Start delivering audio (from the beginning of the file / the device)."""
        try:
            # opened at 16 kHz: the host API converts from the device's rate
            self.stream = self.sd.RawInputStream(samplerate=SAMPLE_RATE, blocksize=self.blocksize,
                                                 device=self.device, channels=1, dtype="int16",
                                                 callback=self._callback)
            self.stream.start()
        except Exception as err:  # noqa: BLE001 - PortAudioError and friends
            self.stream = None
            raise SpeechError(f"cannot open the audio input device {self.device!r}: {err}; "
                              f"check the input device in the Voice Anim preferences") from err

    def stop(self) -> None:
        """Stop delivering audio."""
        if self.stream is not None:
            try:
                self.stream.stop()
                self.stream.close()
            finally:
                self.stream = None

    def read(self, timeout: float = 0.1) -> bytes | None:
        """The next chunk of 16 kHz mono int16 bytes, or None when none came within ``timeout``."""
        try:
            pcm = self.queue.get(timeout=timeout)
        except queue.Empty:
            return None
        self.level = _rms(pcm)
        if any(pcm):
            self._zero_samples = 0
            self.warning = ""
        else:
            self._zero_samples += len(pcm) // 2
            if self._zero_samples >= 2 * SAMPLE_RATE:
                self.warning = self.ZERO_WARNING
        return pcm

