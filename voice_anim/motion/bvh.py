"""BVH reading and normalisation (numpy only, no bpy); writing is :mod:`.bvh_writer`, re-exported.

:func:`read_bvh` parses any hierarchy (several roots too), any channel order per joint, position
channels on any joint, End Sites, tabs, CRLF, numbers such as ``.0083333`` and a declared frame
count that differs from the data (accepted with a warning in ``Motion.warnings``). Malformed input
raises :class:`~voice_anim.errors.BVHError` with the line number; the parser is iterative (no
recursion), reads each token once, and so never hangs on garbage (fuzzed in
``tests/core/test_bvh_fuzz.py``).

A :class:`Motion` (defined in :mod:`.clip`, re-exported here) keeps the clip in FILE units and
axes. Position channels carry the *full* local translation of their joint (what Blender's
exporter and the Bandai-Namco files write), so a component that has a channel replaces the
OFFSET component; components without a channel keep the OFFSET. :func:`normalize` returns a
copy in Y-up metres (it detects CMU units of about 5.6 cm, centimetres, inches, metres and
millimetres, and Z-up files) and records what it did in ``Motion.meta`` (``unit_scale`` metres per file unit, ``up``).

Additions beyond the shared API:

* ``Motion.meta``: a dict of facts gathered on the way (``unit_scale``, ``up``, ``source_units``).
* ``Motion.end_site_positions()``: (F, J, 3) world position of each joint's End Site (NaN where
  the joint has none).
* ``Motion.from_arrays(names, parents, offsets, local_quaternions, root_positions, frame_time,
  ...)``: builds a Motion with ZXY rotation channels (root also XYZ position channels).
* ``Motion.rotation_orders``: per joint, the applied rotation order (``'YXZ'`` for channels
  ``Zrotation Xrotation Yrotation``), ``''`` for a joint without rotation channels.
* ``Motion.subset_frames(index)`` and ``Motion.resample(fps)``.
* :func:`motion_from_pose_arrays`: a Motion from an armature's rest pose + pose-bone
  quaternions/locations (the "Retarget Selected Armature" route), armature axes.
* ``Motion.from_arrays`` takes BVH-style local quaternions: each joint's rotation relative to
  its parent, in world-aligned rest (OFFSET) axes.
"""
from __future__ import annotations

import os
import re
import warnings as _warnings
from pathlib import Path

import numpy as np

from ..errors import BVHError
from ..limits import MAX_BVH_BYTES, MAX_DEPTH, MAX_FPS, MAX_FRAME_TIME, MAX_FRAMES, MAX_JOINTS, check
from . import rotations as rot

# the writer's API, re-exported
from .bvh_writer import motion_to_text, write_bvh  # noqa: F401 - re-export
from .clip import BVHJoint, Motion, motion_from_pose_arrays

__all__ = ["BVHJoint", "Motion", "read_bvh", "write_bvh", "motion_to_text", "normalize", "BVHError",
           "motion_from_pose_arrays", "CMU_UNIT_METRES"]

CMU_UNIT_METRES = 0.056444  # cgspeed CMU files: (1/0.45) inch, about 5.6 cm

_CHANNEL_NAMES = {c.lower(): c for c in
                  ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")}
_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_MAX_CHANNELS = 6


# --------------------------------------------------------------------------- reading
def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def read_bvh(path_or_text, *, path: str | None = None) -> Motion:
    """Parse a BVH file (path) or BVH text. Raises BVHError(message, path, line).

    A file is read as bytes and its MOTION block parsed in chunks straight into one float64
    array (memory about twice the file size); files over :data:`~voice_anim.limits.MAX_BVH_BYTES`
    are refused before they are read."""
    if isinstance(path_or_text, (bytes, bytearray)):
        return _parse_bytes(bytes(path_or_text), path)
    if isinstance(path_or_text, Path) or (isinstance(path_or_text, str) and "\n" not in path_or_text
                                          and not path_or_text.lstrip().upper().startswith("HIERARCHY")):
        path = str(path_or_text)
        try:
            size = os.stat(path).st_size
            check("file size (bytes)", size, MAX_BVH_BYTES, BVHError, path=path,
                  hint="split the take into shorter files")
            with open(path, "rb") as fh:
                raw = fh.read()
        except IsADirectoryError:
            raise BVHError("is a folder, not a BVH file", path) from None
        except OSError as exc:
            raise BVHError(f"cannot read the file ({exc.strerror or exc}); check the path", path) from None
        return _parse_bytes(raw, path)
    return _parse(str(path_or_text), path)


_MOTION_LINE = re.compile(rb"(?mi)^[ \t]*MOTION[ \t]*\r?$")
_PLAIN_DATA = b"0123456789.+-eE \t\r\n"
_CHUNK_BYTES = 8 << 20


def _parse_bytes(raw: bytes, path: str | None) -> Motion:
    """:func:`_parse` for the bytes of a file, without decoding or splitting its MOTION block
    when that block holds only plain numbers (otherwise the whole text goes to :func:`_parse`,
    which gives the same result for any input)."""
    if _hint_utf16(raw):
        raise BVHError("the file is UTF-16 text; save it as UTF-8 or ASCII (a BVH file is plain "
                       "text)", path, 1)
    m = _MOTION_LINE.search(raw)
    if m is None or b"\r" in raw[:m.start()].replace(b"\r\n", b"\n"):
        return _parse(_decode(raw), path)
    head = _decode(raw[:m.start()])
    lines = head.splitlines()
    if len(lines) != raw.count(b"\n", 0, m.start()):
        return _parse(_decode(raw), path)
    tok = _Tokens(lines, path)
    if tok.motion_line is not None:
        return _parse(_decode(raw), path)
    tok.motion_line = len(lines) + 1
    warnings: list[str] = []
    joints = _parse_hierarchy(tok, warnings)
    n_ch = sum(len(j.channels) for j in joints)
    header, data_off = _header_lines(raw, m.end())
    declared, frame_time, li = _parse_motion_header([""] * tok.motion_line + header,
                                                    tok.motion_line, path)
    data = _chunked_table(raw, data_off, n_ch, path, li + 1) if n_ch else None
    if data is None:
        return _parse(_decode(raw), path)
    return _finish(joints, frame_time, data, declared, path, warnings)


def _hint_utf16(raw: bytes) -> bool:
    """Whether ``raw`` looks like UTF-16 text (a BOM, or every other byte zero)."""
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return True
    sample = raw[:200]
    return len(sample) >= 20 and sample.count(0) >= len(sample) // 3


def _header_lines(raw: bytes, pos: int) -> tuple[list[str], int]:
    """The lines after MOTION up to and including the second non-blank one (``Frames:`` and
    ``Frame Time:``), and the offset of the line after them."""
    out: list[str] = []
    nonblank = 0
    if raw.startswith(b"\n", pos):
        pos += 1
    while nonblank < 2 and pos < len(raw):
        end = raw.find(b"\n", pos)
        end = len(raw) if end < 0 else end
        line = _decode(raw[pos:min(end, pos + 4096)]).rstrip("\r")
        out.append(line)
        nonblank += bool(line.strip())
        pos = end + 1
    return out, min(pos, len(raw))


def _chunked_table(raw: bytes, start: int, n_ch: int, path, first_line: int) -> np.ndarray | None:
    """(F, n_ch) float64 from ``raw[start:]`` parsed in chunks of about 8 MB, each by
    :func:`_fast_table`; None when some chunk holds anything but plain rows of ``n_ch``
    numbers (the caller then takes the general path). More than MAX_FRAMES rows: BVHError."""
    parts, rows, pos, n = [], 0, start, len(raw)
    while pos < n:
        end = raw.find(b"\n", min(pos + _CHUNK_BYTES, n))
        end = n if end < 0 else end + 1
        chunk = raw[pos:end]
        pos = end
        if chunk.translate(None, _PLAIN_DATA):
            return None
        if not chunk.strip():
            continue
        table = _decimal_table(chunk, n_ch)
        if table is None:
            table = _fast_table(chunk.decode("ascii").splitlines(), n_ch)
        if table is None:
            return None
        rows += table.shape[0]
        check("frames in the file", rows, MAX_FRAMES, BVHError, path=path, line=first_line,
              hint="split the take into shorter files")
        parts.append(table)
    if not parts:
        return np.zeros((0, n_ch))
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


class _Tokens:
    """The HIERARCHY of a BVH text as tokens with their 1-based line numbers, read once from the
    start up to the line that begins with MOTION; every BVHError it raises names ``path`` and the
    line of the token at fault."""

    def __init__(self, lines: list[str], path: str | None):
        self.path = path
        self.items: list[tuple[str, int]] = []
        self.motion_line: int | None = None  # the line of the MOTION keyword, if any
        for ln, line in enumerate(lines, 1):
            toks = _TOKEN.findall(line)
            if toks and toks[0].upper() == "MOTION":
                self.motion_line = ln
                break
            self.items.extend((t, ln) for t in toks)
        self.pos = 0

    def more(self) -> bool:
        """Whether tokens are left."""
        return self.pos < len(self.items)

    def peek(self) -> tuple[str, int] | None:
        """The next token and its line without taking it, or None at the end."""
        return self.items[self.pos] if self.pos < len(self.items) else None

    def last_line(self) -> int:
        """The line of the last token (1 when there is none)."""
        return self.items[-1][1] if self.items else 1

    def first_line(self) -> int:
        """The line of the first token (1 when there is none)."""
        return self.items[0][1] if self.items else 1

    def take(self, what: str) -> tuple[str, int]:
        """The next token and its line; BVHError naming ``what`` when the hierarchy has ended."""
        if self.pos >= len(self.items):
            raise BVHError(f"file ends inside the HIERARCHY while expecting {what}; "
                           "the file is truncated or not a BVH file", self.path,
                           self.motion_line or self.last_line())
        t = self.items[self.pos]
        self.pos += 1
        return t

    def number(self, what: str) -> float:
        """The next token as a finite float; BVHError naming ``what`` otherwise."""
        t, ln = self.take(what)
        try:
            v = float(t)
        except ValueError:
            raise BVHError(f"expected a number for {what}, found {t!r}", self.path, ln) from None
        if not np.isfinite(v):
            raise BVHError(f"{what} is not a finite number ({t!r})", self.path, ln)
        return v

    def expect(self, word: str, context: str) -> None:
        """Take the next token, which must be ``word`` (case-insensitive); otherwise BVHError
        ``"expected <word> <context>, found <token>"``."""
        shown = f"'{word}'" if word == "{" else word
        t, ln = self.take(shown)
        if t.upper() != word.upper():
            raise BVHError(f"expected {shown} {context}, found {t!r}", self.path, ln)


def _parse(text: str, path: str | None) -> Motion:
    """A :class:`Motion` from BVH text (``path`` only names the file in errors and the result)."""
    lines = text.splitlines()
    warnings: list[str] = []
    tok = _Tokens(lines, path)
    joints = _parse_hierarchy(tok, warnings)
    if tok.motion_line is None:
        raise BVHError("no MOTION section; the file is truncated", path, len(lines))
    declared, frame_time, li = _parse_motion_header(lines, tok.motion_line, path)
    n_ch = sum(len(j.channels) for j in joints)
    check("frames in the file", sum(1 for ln in lines[li:] if ln.strip()), MAX_FRAMES, BVHError,
          path=path, line=li + 1, hint="split the take into shorter files")
    data = _parse_frames(lines[li:], li + 1, n_ch, path, warnings)
    return _finish(joints, frame_time, data, declared, path, warnings)


def _finish(joints, frame_time, data, declared, path, warnings) -> Motion:
    """The Motion, with the warnings about the frame count."""
    if declared != data.shape[0]:
        warnings.append(f"header declares {declared} frames but the file has {data.shape[0]}; "
                        f"using {data.shape[0]}")
    if data.shape[0] == 0:
        warnings.append("the file has no frames")
    return Motion(joints, frame_time, data, path, warnings, {})


def _parse_hierarchy(tok: _Tokens, warnings: list[str]) -> list[BVHJoint]:
    """The joints of the HIERARCHY, parents before children; iterative (a stack of open
    braces), so any nesting depth parses without recursion."""
    path = tok.path
    first = tok.peek()
    if first is None or first[0].upper() != "HIERARCHY":
        found = first[0] if first else ("MOTION" if tok.motion_line else "nothing")
        raise BVHError(f"a BVH file starts with HIERARCHY, found {found!r}; is this a BVH file?",
                       path, tok.first_line())
    tok.pos = 1
    joints: list[BVHJoint] = []
    stack: list[int | None] = []  # open braces: joint index, or None for an End Site
    seen_names: set[str] = set()
    while tok.more():
        t, ln = tok.take("ROOT, JOINT, End Site or '}'")
        kw = t.upper()
        if kw in ("ROOT", "JOINT"):
            check("joints", len(joints) + 1, MAX_JOINTS, BVHError, path=path, line=ln)
            check("joint depth", sum(1 for k in stack if k is not None) + 1, MAX_DEPTH, BVHError,
                  path=path, line=ln, hint="is the hierarchy's nesting broken?")
            joints.append(_parse_joint(tok, kw, ln, stack, seen_names, warnings))
            stack.append(len(joints) - 1)
        elif kw == "END":
            _parse_end_site(tok, ln, stack, joints)
            stack.append(None)
        elif t == "}":
            if not stack:
                raise BVHError("unmatched '}'", path, ln)
            stack.pop()
        else:
            raise BVHError(f"unexpected {t!r} in HIERARCHY; expected ROOT, JOINT, End Site or '}}'",
                           path, ln)
    if stack:
        raise BVHError(f"{len(stack)} unclosed '{{' at the end of HIERARCHY", path,
                       tok.motion_line or tok.last_line())
    if not joints:
        raise BVHError("HIERARCHY has no ROOT joint", path, tok.first_line())
    return joints


def _parse_joint(tok: _Tokens, kw: str, ln: int, stack: list, seen_names: set[str],
                 warnings: list[str]) -> BVHJoint:
    """The ROOT or JOINT (``kw``, on line ``ln``) after its keyword: name, '{', OFFSET and
    CHANNELS. Its parent is the joint of the innermost open brace."""
    path = tok.path
    if kw == "JOINT" and (not stack or stack[-1] is None):
        raise BVHError("JOINT outside of a ROOT block", path, ln)
    if kw == "ROOT" and stack:
        raise BVHError("ROOT inside another joint; a ROOT starts a new hierarchy", path, ln)
    name = _joint_name(tok, kw, ln, seen_names, warnings)
    tok.expect("{", f"after {kw} {name}")
    tok.expect("OFFSET", f"in joint {name}")
    off = np.array([tok.number(f"the OFFSET of {name}") for _ in range(3)])
    channels: list[str] = []
    nxt = tok.peek()
    if nxt is not None and nxt[0].upper() == "CHANNELS":
        tok.take("CHANNELS")
        channels = _parse_channels(tok, name)
    parent = stack[-1] if stack else -1
    return BVHJoint(name, -1 if parent is None else parent, off, channels)


def _joint_name(tok: _Tokens, kw: str, ln: int, seen_names: set[str], warnings: list[str]) -> str:
    """The joint name: the tokens after ``kw`` on its line up to '{' (a name may hold spaces); a
    repeated name gets a ``.2``, ``.3``... suffix and a warning."""
    name_parts = []
    while tok.more() and tok.items[tok.pos][0] != "{" and tok.items[tok.pos][1] == ln:
        name_parts.append(tok.items[tok.pos][0])
        tok.pos += 1
    if not name_parts:
        raise BVHError(f"{kw} without a joint name", tok.path, ln)
    name = " ".join(name_parts)
    if name in seen_names:
        base, k = name, 2
        while f"{base}.{k}" in seen_names:
            k += 1
        name = f"{base}.{k}"
        warnings.append(f"line {ln}: duplicate joint name {base!r} renamed to {name!r}")
    seen_names.add(name)
    return name


def _parse_channels(tok: _Tokens, name: str) -> list[str]:
    """The count and names after CHANNELS, canonical spelling (``Xposition`` ...), each once."""
    path = tok.path
    cnt_t, cnt_ln = tok.take("the channel count")
    try:
        cnt = int(cnt_t)
    except ValueError:
        raise BVHError(f"channel count of {name} must be an integer, found {cnt_t!r}",
                       path, cnt_ln) from None
    if not 0 <= cnt <= _MAX_CHANNELS:
        raise BVHError(f"joint {name} declares {cnt} channels; a BVH joint has 0 to 6",
                       path, cnt_ln)
    channels: list[str] = []
    for _ in range(cnt):
        c, chln = tok.take(f"a channel name of {name}")
        canon = _CHANNEL_NAMES.get(c.lower())
        if canon is None:
            raise BVHError(f"unknown channel {c!r} in joint {name}; expected one of "
                           "Xposition Yposition Zposition Xrotation Yrotation Zrotation "
                           f"(declared count {cnt})", path, chln)
        if canon in channels:
            raise BVHError(f"channel {canon} repeated in joint {name}", path, chln)
        channels.append(canon)
    return channels


def _parse_end_site(tok: _Tokens, ln: int, stack: list, joints: list[BVHJoint]) -> None:
    """The End Site after its ``End`` keyword (line ``ln``): sets the owner joint's end_site
    (the first one, when a joint has several)."""
    path = tok.path
    s, sln = tok.take("Site")
    if s.upper() != "SITE":
        raise BVHError(f"expected 'End Site', found 'End {s}'", path, sln)
    if not stack or stack[-1] is None:
        raise BVHError("End Site outside of a joint", path, ln)
    tok.expect("{", "after End Site")
    tok.expect("OFFSET", "in End Site")
    es = np.array([tok.number("the End Site OFFSET") for _ in range(3)])
    owner = joints[stack[-1]]
    if owner.end_site is None:
        owner.end_site = es


def _parse_motion_header(lines: list[str], motion_line: int, path) -> tuple[int, float, int]:
    """(declared frame count, frame time, index of the first data line) from the ``Frames:``
    and ``Frame Time:`` lines after MOTION (blank lines skipped)."""
    li = motion_line  # index of the next line (0-based == motion_line)

    def header(label: str) -> tuple[str, int]:
        nonlocal li
        while li < len(lines) and not lines[li].strip():
            li += 1
        if li >= len(lines):
            raise BVHError(f"MOTION section ends before '{label}'", path, len(lines))
        line = lines[li].strip()
        li += 1
        key, sep, value = line.partition(":")
        if not sep or " ".join(key.split()).lower() != label.lower():
            raise BVHError(f"expected '{label}: ...', found {line[:60]!r}", path, li)
        return value.strip(), li

    v, vln = header("Frames")
    try:
        count = float(v)
    except ValueError:
        raise BVHError(f"frame count must be a number, found {v!r}", path, vln) from None
    declared = int(check("Frames", count, MAX_FRAMES, BVHError, lo=0, path=path, line=vln))
    v, vln = header("Frame Time")
    try:
        frame_time = float(v)
    except ValueError:
        raise BVHError(f"frame time must be a number, found {v!r}", path, vln) from None
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise BVHError(f"frame time must be a positive number of seconds, found {v!r}", path, vln)
    check("Frame Time (seconds)", frame_time, MAX_FRAME_TIME, BVHError, lo=1.0 / MAX_FPS,
          path=path, line=vln, hint=f"the frame rate must be at most {MAX_FPS:g} fps")
    return declared, frame_time, li


def _parse_frames(data_lines: list[str], first_line: int, n_ch: int, path, warnings) -> np.ndarray:
    """Frame rows -> (F, C) array. Fast path: one C-level parse of the whole block
    (``np.fromstring``), taken only when the block holds plain decimal numbers and nothing else;
    otherwise one split + one float conversion, then the line-by-line path for errors."""
    if n_ch == 0:
        return np.zeros((sum(1 for ln in data_lines if ln.strip()), 0))
    table = _fast_table(data_lines, n_ch)
    if table is not None:
        return table
    blob = "\n".join(data_lines)
    values = _fast_floats(blob)
    if values is None:
        try:
            values = np.array(blob.split(), dtype=float)
        except ValueError:
            values = None
    if values is not None and len(values) % n_ch == 0 and np.isfinite(values).all():
        rows = [ln for ln in data_lines if ln.strip()]
        if len(rows) * n_ch != len(values):
            warnings.append(f"frame rows are not one per line; read {len(values) // n_ch} frames "
                            f"of {n_ch} values")
        return values.reshape(-1, n_ch)
    # Slow path: locate the bad line, accept a truncated last frame with a warning.
    frames = []
    nonblank = [(k, ln) for k, ln in enumerate(data_lines) if ln.strip()]
    for idx, (k, ln) in enumerate(nonblank):
        parts = ln.split()
        lineno = first_line + k
        try:
            row = np.array(parts, dtype=float)
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise BVHError(f"frame {idx + 1}: {bad[:30]!r} is not a number", path, lineno) from None
        if not np.isfinite(row).all():
            raise BVHError(f"frame {idx + 1} holds a non-finite value (nan/inf)", path, lineno)
        if len(row) != n_ch:
            if idx == len(nonblank) - 1 and len(row) < n_ch:
                warnings.append(f"line {lineno}: last frame has {len(row)} of {n_ch} values "
                                "(truncated file); dropped it")
                break
            raise BVHError(f"frame {idx + 1} has {len(row)} values but the HIERARCHY declares "
                           f"{n_ch} channels", path, lineno)
        frames.append(row)
    return np.array(frames, float).reshape(-1, n_ch)


def _fast_table(data_lines: list[str], n_ch: int) -> np.ndarray | None:
    """(F, n_ch) from numpy's C text reader when every non-blank line holds exactly ``n_ch``
    finite numbers (no comment character, no other separator); None otherwise, and the caller
    takes the general path (which also reports errors and irregular rows)."""
    try:
        with _warnings.catch_warnings():
            _warnings.simplefilter("error")  # e.g. "input contained no data": not the fast path
            table = np.loadtxt(data_lines, dtype=float, comments=None, delimiter=None, ndmin=2)
    except Exception:  # noqa: BLE001 - any refusal means: use the general path
        return None
    if table.ndim != 2 or table.shape[1] != n_ch or table.shape[0] == 0 or \
            not np.isfinite(table).all():
        return None
    return table


_MAX_DIGITS = 15  # a mantissa of at most 15 digits is exact in float64 (< 2^53)
_P10F = 10.0 ** np.arange(_MAX_DIGITS + 2)  # exact powers of ten
_P10I = 10 ** np.arange(_MAX_DIGITS + 2, dtype=np.int64)


def _decimal_table(chunk: bytes, n_ch: int) -> np.ndarray | None:
    """(F, n_ch) from ``chunk`` (bytes of plain data: digits, ``.+-eE``, blanks) when every
    line holds exactly ``n_ch`` fixed-point numbers (``[sign] digits [. digits]``, at most 15
    digits) separated by single blanks; None otherwise (the caller then uses numpy's reader).

    The same values as ``float(text)``, element for element: the digits make an exact integer
    mantissa ``m`` (< 2^53) and ``m / 10^k`` (k <= 15, so ``10^k`` is exact too) is one correctly
    rounded division, Clinger's fast path. Vectorized over the tokens of each length: one pass
    per byte column instead of numpy's text reader's per-character loop."""
    if b"e" in chunk or b"E" in chunk or chunk.count(b"\r") != chunk.count(b"\r\n"):
        return None
    b = np.frombuffer(chunk, np.uint8)
    in_token = np.zeros(len(b) + 2, bool)
    np.greater(b, 32, out=in_token[1:-1])  # the blanks are the bytes <= 32 (space, tab, CR, LF)
    edges = np.flatnonzero(in_token[1:] != in_token[:-1])
    starts, ends = edges[0::2], edges[1::2]
    n_tok = len(starts)
    gaps = starts[1:] - ends[:-1]
    if n_tok == 0 or n_tok % n_ch or gaps.max(initial=1) > 2:
        return None  # not whole rows, or runs of blanks (leading, trailing, doubled, blank lines)
    after = b[ends[:-1]]
    crlf = gaps == 2
    if np.any(crlf & (after != 13)):
        return None  # two blanks that are not CR LF (every CR is followed by LF, checked above)
    breaks = np.zeros(n_tok - 1, dtype=bool)
    breaks[n_ch - 1::n_ch] = True  # the blank after each row's last token is its line break
    length = ends - starts
    if not np.array_equal(crlf | (after == 10), breaks) or length.max() > _MAX_DIGITS + 2:
        return None
    values = np.empty(n_tok)
    counts = np.bincount(length)
    for n_bytes in np.flatnonzero(counts):
        sel = np.flatnonzero(length == n_bytes) if counts[n_bytes] != n_tok else slice(None)
        v = _fixed_point(b, starts[sel], int(n_bytes))
        if v is None:
            return None
        values[sel] = v
    return values.reshape(-1, n_ch)


def _fixed_point(b: np.ndarray, starts: np.ndarray, n_bytes: int) -> np.ndarray | None:
    """The values of the tokens of ``n_bytes`` bytes at ``starts`` in ``b`` (see
    :func:`_decimal_table`), or None when one is not ``[sign] digits [. digits]``."""
    n = len(starts)
    a = np.zeros(n, np.int64)  # the digits as one integer, the dot counted as a 0 digit
    n_dig = np.zeros(n, np.uint8)
    n_dot = np.zeros(n, np.uint8)
    dot_at = np.zeros(n, np.uint8)
    neg = signed = None
    for c in range(n_bytes):
        d = b[starts + c]
        d -= np.uint8(48)  # '0' -> 0 ... '9' -> 9; '.' -> 254, '-' -> 253, '+' -> 251
        isd = d < 10
        isdot = d == 254
        if c == 0:
            neg = d == 253
            signed = neg | (d == 251)
        n_dig += isd
        n_dot += isdot
        if c:
            dot_at += isdot * np.uint8(c)
        d *= isd
        a *= 10
        a += d
    # each byte a digit, but at most one dot and a leading sign; 1 to 15 digits
    if np.any(n_dig + n_dot + signed != n_bytes) or n_dot.max() > 1 or n_dig.min() < 1 \
            or n_dig.max() > _MAX_DIGITS:
        return None
    has_dot = n_dot == 1
    frac = np.where(has_dot, n_bytes - 1 - dot_at.astype(np.int64), 0)  # digits after the dot
    right = a % _P10I[frac]
    mant = np.where(has_dot, (a - right) // 10 + right, a)  # the dot's 0 digit taken out
    v = mant.astype(np.float64) / _P10F[frac]
    np.negative(v, out=v, where=neg)
    return v


_NUMBER_BYTES = b"0123456789.+-eE \t\n\r\f\v"


def _fast_floats(blob: str) -> np.ndarray | None:
    """All numbers of ``blob`` parsed in C, or None when the block holds anything but decimal
    numbers and whitespace (letters, nan/inf, separators...) or does not parse to its end; the
    caller then takes the exact Python ``float`` path, which also locates errors."""
    try:
        raw = blob.encode("ascii")
    except UnicodeEncodeError:
        return None
    if raw.translate(None, _NUMBER_BYTES):
        return None
    with _warnings.catch_warnings():
        _warnings.simplefilter("error")  # a partial parse warns (DeprecationWarning): refuse it
        try:
            return np.fromstring(raw, dtype=float, sep=" ")
        except (ValueError, DeprecationWarning):
            return None


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


# --------------------------------------------------------------------------- normalisation
_UP_TO_Y = {  # rotation matrix taking the detected up axis onto +Y (right-handed)
    "Y": np.eye(3),
    "-Y": np.diag([1.0, -1.0, -1.0]),
    "Z": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),  # (x, y, z) -> (x, z, -y)
    "-Z": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
    "X": np.array([[0, 1.0, 0], [-1.0, 0, 0], [0, 0, 1.0]]),
    "-X": np.array([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]]),
}
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "in": 0.0254, "cmu": CMU_UNIT_METRES,
          "dm": 0.1}


def _sample_world(motion: Motion, n: int = 60) -> np.ndarray:
    F = motion.n_frames
    if F == 0:
        return motion.rest_positions()[None]
    idx = np.unique(np.linspace(0, F - 1, min(F, n)).astype(int))
    return motion.subset_frames(idx).world_positions()


def detect_up(motion: Motion) -> str:
    """Up axis of the file ('Y', 'Z', '-Y', ...): head (and hips) above feet over the clip when names say
    which joints those are, else the axis of the largest extent of the posed skeleton (Y when
    its extent is at least 0.8 of the largest)."""
    names = [n.lower() for n in motion.names]
    head = [i for i, n in enumerate(names) if "head" in n and "end" not in n]
    feet = [i for i, n in enumerate(names) if any(k in n for k in ("foot", "ankle", "toe"))]
    world = _sample_world(motion)
    if head and feet:
        v = np.median(world[:, head].mean(1) - world[:, feet].mean(1), axis=0)
        hips = [i for i, n in enumerate(names) if n.rsplit(":", 1)[-1] in ("hips", "hip", "pelvis")]
        if hips:  # the hips are above the feet too (an animal's head is as far in front as up)
            v = v + np.median(world[:, hips].mean(1) - world[:, feet].mean(1), axis=0)
    else:
        ext = world.max(axis=(0, 1)) - world.min(axis=(0, 1))
        axis = int(np.argmax(ext))
        v = np.zeros(3)
        root = world[:, 0].mean(0)[axis]
        v[axis] = 1.0 if world[..., axis].max() - root >= root - world[..., axis].min() else -1.0
        if ext[1] >= 0.8 * ext[axis]:
            # BVH is Y-up by convention: a T-pose's arm span may exceed its height, and the hips
            # sit near the middle of it; -Y only when the root is clearly nearer the top
            root = world[:, 0].mean(0)[1]
            axis, v = 1, np.array([0.0, 1.0, 0.0])
            if root - world[..., 1].min() > 1.5 * (world[..., 1].max() - root):
                v[1] = -1.0
    axis = int(np.argmax(np.abs(v)))
    name = "XYZ"[axis]
    return name if v[axis] >= 0 else "-" + name


def detect_unit_scale(motion: Motion, up: str = "Y") -> tuple[float, str]:
    """(metres per file unit, unit name) from the skeleton height along ``up``."""
    names = motion.names
    if {"Hips", "LowerBack", "LHipJoint", "RHipJoint"} <= set(names):
        return CMU_UNIT_METRES, "cmu"
    ax = "XYZ".index(up[-1])
    rest = motion.rest_positions()
    ends = [rest[i] + j.end_site for i, j in enumerate(motion.joints) if j.end_site is not None]
    pts = np.concatenate([rest, np.array(ends).reshape(-1, 3)], axis=0)
    h_rest = float(np.ptp(pts[:, ax]))
    h_pose = float(np.ptp(_sample_world(motion, 20)[..., ax], axis=1).max())
    h = max(h_rest, h_pose)
    if h <= 0:
        return 1.0, "m"
    if h < 3.5:
        return 1.0, "m"
    if h < 9:
        return 0.25, "dm"  # unusual; rare
    if h < 45:
        return CMU_UNIT_METRES, "cmu"
    if h < 90:
        return 0.0254, "inch"
    if h < 400:
        return 0.01, "cm"
    return 0.001, "mm"


def normalize(motion: Motion, *, units: str | float = "auto", up: str = "auto") -> Motion:
    """Copy of ``motion`` in Y-up metres. ``units``: 'auto', a name (m, cm, mm, inch, cmu) or
    metres per file unit; ``up``: 'auto' or 'Y', 'Z', '-Z', ..."""
    if motion.meta.get("normalized"):
        return motion
    up_axis = detect_up(motion) if up == "auto" else up.upper()
    if up_axis not in _UP_TO_Y:
        raise BVHError(f"unknown up axis {up!r}; use auto, Y, Z, -Y, -Z, X or -X", motion.path)
    if units == "auto":
        scale, unit_name = detect_unit_scale(motion, up_axis)
    elif isinstance(units, str):
        if units.lower() not in _UNITS:
            raise BVHError(f"unknown units {units!r}; use auto, m, cm, mm, inch or cmu", motion.path)
        scale, unit_name = _UNITS[units.lower()], units.lower()
    else:
        scale, unit_name = float(units), "custom"
    out = motion.copy()
    if up_axis == "Y":
        for j in out.joints:
            j.offset = j.offset * scale
            if j.end_site is not None:
                j.end_site = j.end_site * scale
        starts = out._channel_starts()
        for ji, j in enumerate(out.joints):
            for k, c in enumerate(j.channels):
                if c.endswith("position"):
                    out.channel_data[:, starts[ji] + k] *= scale
    else:
        m = _UP_TO_Y[up_axis]
        qm = rot.qfrom_matrix(m)
        lq = motion.local_rotations()
        lq = rot.qmul(rot.qmul(qm, lq), rot.qconj(qm))
        lp = motion.local_positions() * scale @ m.T
        has_pos = [any(c.endswith("position") for c in j.channels) for j in motion.joints]
        joints, cols = [], []
        for i, j in enumerate(motion.joints):
            chans = []
            if has_pos[i]:
                chans += ["Xposition", "Yposition", "Zposition"]
                cols.append(lp[:, i])
            if any(c.endswith("rotation") for c in j.channels) or i == 0:
                chans += ["Zrotation", "Xrotation", "Yrotation"]
                e = rot.qto_euler(lq[:, i], "YXZ")
                cols.append(np.degrees(rot.unwrap_euler(e, "YXZ"))[:, ::-1])
            es = None if j.end_site is None else m @ j.end_site * scale
            joints.append(BVHJoint(j.name, j.parent, m @ j.offset * scale, chans, es))
        out = Motion(joints, motion.frame_time,
                     np.concatenate(cols, axis=1) if cols else np.zeros((motion.n_frames, 0)),
                     motion.path, list(motion.warnings), dict(motion.meta))
    out.meta.update(normalized=True, unit_scale=scale, source_units=unit_name, up=up_axis)
    return out
