"""BVH writing (numpy only, no bpy): :func:`motion_to_text` and the atomic :func:`write_bvh`.

Frame rows are ``%.6g`` text, the bytes ``np.savetxt(fmt="%.6g")`` writes, built in numpy
(:func:`_format_g6`) rather than by formatting each cell in Python; other precisions take the
plain ``%``-formatting path.
"""
from __future__ import annotations

import os
import tempfile

import numpy as np

from .clip import Motion

__all__ = ["motion_to_text", "write_bvh"]


def _format_rows(data: np.ndarray, decimals: int = 6) -> str:
    """The frame rows as ``np.savetxt(fmt="%.{d}g", delimiter=" ")`` writes them, after rounding
    to ``decimals`` decimals. For ``decimals == 6`` the text is built in numpy
    (:func:`_format_g6`), byte for byte the text of ``%``-formatting."""
    if not data.size:
        return ""
    data = np.asarray(data, dtype=float)
    if data.ndim == 1:  # savetxt writes a 1-D array as one column
        data = data[:, None]
    data = np.round(data, decimals) + 0.0
    if decimals == 6:
        return _format_g6(data)
    return _format_rows_python(data, decimals)


def _format_rows_python(data: np.ndarray, decimals: int) -> str:
    # ``row_fmt % tuple(row)`` as savetxt does, from one whole-block format string; a column of
    # one value throughout (a locked DOF: zeros) goes into the format as its text
    n_rows, n_cols = data.shape
    cell = f"%.{decimals}g"
    const = (data == data[:1]).all(axis=0)
    row_fmt = " ".join([(cell % data[0, k]).replace("%", "%%") if const[k] else cell
                        for k in range(n_cols)]) + "\n"
    return (row_fmt * n_rows) % tuple(data[:, ~const].ravel().tolist())


def _g6_tables() -> tuple[np.ndarray, ...]:
    """Four-byte pieces of a ``%.6g`` cell (NUL = nothing), as uint32 lookup tables indexed by a
    3-digit group plus 1000 x a flag (see :func:`_format_g6`)."""
    def table(pieces):
        raw = b"".join(p.encode("ascii").ljust(4, b"\0")[:4] if isinstance(p, str) else p
                       for p in pieces)
        return np.frombuffer(raw, dtype="<u4").copy()

    def strip0(k):  # 3 fraction digits without their trailing zeros
        return f"{k:03d}".rstrip("0")

    nul = b"\0" * 4
    sign_hi = table([b"\0" + (f"{k}".encode() if k else b"").rjust(3, b"\0") for k in range(1000)] +
                    [b"-" + (f"{k}".encode() if k else b"").rjust(3, b"\0") for k in range(1000)] +
                    [b"\x01\0\0\0"])  # [2000]: the marker of a cell left to Python
    # [2001 + k] / [2000 + k]: the two halves of the exponent notation of k 1e-6, 0 < k < 100
    tiny = ["%.6g" % (k / 1e6) for k in range(1, 100)]
    lo = table([f"{k}" for k in range(1000)] + [f"{k:03d}" for k in range(1000)] + [nul] +
               [t[:4] for t in tiny])
    frac1 = table([nul] + ["." + strip0(k) for k in range(1, 1000)] +
                  ["." + f"{k:03d}" for k in range(1000)] + [t[4:] for t in tiny])
    frac2 = table([strip0(k) if k else nul for k in range(1000)] + [f"{k:03d}" for k in range(1000)])
    frac3 = table([strip0(k).ljust(3, "\0") + " " for k in range(1000)] +
                  [strip0(k).ljust(3, "\0") + "\n" for k in range(1000)])
    # the four-word cells of a block without integer parts of 1000 or more: sign and units in
    # one word ([2001 + k] / [2100 + k] and frac1_4[1999 + k]: tiny values split 3 + 4)
    sign_lo = table([b"\0" + f"{k}".encode().rjust(3, b"\0") for k in range(1000)] +
                    [b"-" + f"{k}".encode().rjust(3, b"\0") for k in range(1000)] + [b"\x01\0\0\0"] +
                    [b"\0" + t[:3].encode() for t in tiny] + [b"-" + t[:3].encode() for t in tiny])
    frac1_4 = frac1.copy()
    frac1_4[2000:] = table([t[3:] for t in tiny])
    return sign_hi, lo, frac1, frac2, frac3, sign_lo, frac1_4


_G6 = _g6_tables()
_POW10 = 10 ** np.arange(19, dtype=np.int64)


def _format_g6(data: np.ndarray) -> str:
    """``"%.6g"`` text of the rows of ``data`` (2-D, rounded to 6 decimals, no -0.0): cells
    joined by spaces, rows ended by newlines, the same bytes as ``%``-formatting.

    Why it is exact: when ``K = rint(|v| 1e6)`` gives back ``|v| == K / 1e6`` (and |v| < 1e6),
    the binary value of ``v`` lies within half an ulp (< 1.2e-10) of the decimal ``K 10^-6``.
    With at most 6 digits in K that decimal is itself the 6-significant-digit rounding; with
    n > 6 digits, dropping n - 6 of them rounds up or down as the dropped digits say, unless they
    are exactly half: then the sign of ``|v| - K 10^-6`` decides, computed exactly (Dekker's
    product; an exact half rounds to even, as printf does). %g prints exponents -4..5 in fixed
    notation without trailing zeros; the exponents -6 and -5 of the rounded values are the 99
    values ``k 1e-6`` (a table of Python's text). The rest (exponents >= 6, non-finite values)
    is formatted by Python."""
    sign_hi, lo_t, frac1, frac2, frac3, sign_lo, frac1_4 = _G6
    n_rows, n_cols = data.shape
    x = data.ravel()
    with np.errstate(invalid="ignore"):
        absx = np.abs(x)
        ok = absx < 999999.0  # False for nan/inf too
        # below 1000 (what most frames hold), K < 1e9: the digit arithmetic fits uint32 (faster)
        dt = np.uint32 if bool((absx < 999.9995).all()) else np.int64
    pow10 = _POW10.astype(dt)[:10] if dt is np.uint32 else _POW10
    absx = np.where(ok, absx, 0.0)
    K = np.rint(absx * 1e6).astype(dt)
    ok &= (K / 1e6) == absx
    tiny = ok & (K > 0) & (K < 100)
    n = np.searchsorted(pow10, K, side="right")  # digits of K (0 for K == 0)
    r = np.maximum(n - 6, 0)  # digits to drop
    p10 = pow10[r]
    q, rem = np.divmod(K, p10)
    half = p10 // dt(2)  # 0 when nothing is dropped
    up = rem > half
    tie = (r > 0) & (rem == half)
    if tie.any():
        t = np.flatnonzero(tie)
        a = absx[t]
        prod = a * 1e6
        c = 134217729.0 * a  # Veltkamp split; 1e6 needs 14 bits, so it splits into itself
        a_hi = c - (c - a)
        a_lo = a - a_hi
        err = (a_hi * 1e6 - prod) + a_lo * 1e6  # prod + err == a * 1e6 exactly
        d = (prod - K[t].astype(float)) + err  # the sign of a * 1e6 - K, exactly
        up[t] = (d > 0) | ((d == 0) & (q[t] % dt(2) == 1))
    q += up.astype(dt)
    carry = q == dt(1_000_000)
    q = np.where(carry, dt(100_000), q)
    r = r + carry
    ok &= (r <= 6) & ((K == 0) | (K >= 100))
    # the printed value q 10^(r - 6): integer part and 9 fraction digits (0 where not ok)
    r6 = np.minimum(r, 6)
    ip, frac = np.divmod(q, pow10[6 - r6])
    fp = frac * pow10[r6 + 3]
    ip = np.where(ok, ip, 0).astype(np.uint32)
    fp = np.where(ok, fp, 0).astype(np.uint32)
    hi, lo = np.divmod(ip, np.uint32(1000))
    f1, f23 = np.divmod(fp, np.uint32(1_000_000))
    f2, f3 = np.divmod(f23, np.uint32(1000))
    neg = np.where(x < 0, 1000, 0)
    i2 = f1 + np.where(f23 > 0, 1000, 0)
    any_tiny = tiny.any()
    if any_tiny:
        i2[tiny] = 1999 + K[tiny]
    fallback = ~(ok | tiny)
    any_fallback = fallback.any()
    last = np.zeros((n_rows, n_cols), np.int64)
    last[:, -1] = 1000
    wide = bool(hi.any())  # an integer part of 1000 or more: a word for its thousands
    cells = np.empty((x.shape[0], 5 if wide else 4), np.uint32)
    if wide:
        i0 = hi + neg
        i1 = lo + np.where(hi > 0, 1000, 0)
        if any_tiny:
            i1[tiny] = 2000 + K[tiny]
        if any_fallback:
            i0[fallback] = 2000
            i1[fallback] = 2000
        cells[:, 0] = sign_hi[i0]
        cells[:, 1] = lo_t[i1]
        cells[:, 2] = frac1[i2]
    else:
        i0 = lo + neg
        if any_tiny:
            i0[tiny] = 2000 + K[tiny] + neg[tiny] // 1000 * 99
        if any_fallback:
            i0[fallback] = 2000
        cells[:, 0] = sign_lo[i0]
        cells[:, 1] = frac1_4[i2]
    cells[:, -2] = frac2[f2 + np.where(f3 > 0, 1000, 0)]
    cells[:, -1] = frac3[f3 + last.ravel()]
    text = cells.astype("<u4", copy=False).tobytes().translate(None, b"\0").decode("ascii")
    if not any_fallback:
        return text
    # each cell left to Python holds one \x01: put Python's text of its value there, in order
    parts = text.split("\x01")
    out = [parts[0]]
    for v, rest in zip(x[fallback].tolist(), parts[1:], strict=True):
        out.append("%.6g" % v)
        out.append(rest)
    return "".join(out)


def _fixed6(v) -> str:
    """An OFFSET triple as the writer prints it: ``%.6f`` cells joined by spaces."""
    return " ".join(f"{float(x):.6f}" for x in v)


def motion_to_text(motion: Motion, decimals: int = 6) -> str:
    """The BVH text of ``motion``: tab-indented HIERARCHY (``%.6f`` offsets), then the MOTION
    header and one ``%.{decimals}g`` row per frame, each line ended by a newline."""
    out = ["HIERARCHY"]
    children: dict[int, list[int]] = {}
    for i, j in enumerate(motion.joints):
        children.setdefault(j.parent, []).append(i)

    # iterative DFS that emits open/close lines
    stack: list[tuple[int, int]] = [(r, 0) for r in reversed(children.get(-1, []))]
    events: list = []
    while stack:
        i, depth = stack.pop()
        if i < 0:  # close marker
            events.append(("close", -i - 1, depth))
            continue
        events.append(("open", i, depth))
        stack.append((-i - 1, depth))
        for c in reversed(children.get(i, [])):
            stack.append((c, depth + 1))
    for kind, i, depth in events:
        j = motion.joints[i]
        ind = "\t" * depth
        if kind == "open":
            out.append(f"{ind}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
            out.append(f"{ind}{{")
            out.append(f"{ind}\tOFFSET {_fixed6(j.offset)}")
            if j.channels:
                out.append(f"{ind}\tCHANNELS {len(j.channels)} {' '.join(j.channels)}")
        else:
            if j.end_site is not None:
                out += [f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {_fixed6(j.end_site)}",
                        f"{ind}\t}}"]
            out.append(f"{ind}}}")
    out += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {motion.frame_time:.7f}"]
    return "\n".join(out) + "\n" + _format_rows(motion.channel_data, decimals)


def write_bvh(path, motion: Motion, *, decimals: int = 6) -> str:
    """Write ``motion`` to ``path`` atomically (temp file in the same folder + os.replace).
    Returns the path written."""
    path = os.fspath(path)
    text = motion_to_text(motion, decimals)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".bvh", dir=folder)
    try:
        with os.fdopen(fd, "w", newline="\n") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path
