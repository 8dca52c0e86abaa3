"""Scene-and-command scripts for headless runs: ``./run demo --script FILE.json``.

A script describes a scene (ground with an optional ramp, characters, targets, box obstacles)
and what is said to it, frame by frame. Every command is one of:

* ``{"frame": 45, "wav": "voice/add_an_obstacle.wav"}``: a recording, recognized by the real
  offline engine (the path is relative to the script). With ``"text"`` as well, the text is
  typed when the recognizer rejects the recording (what a user without a microphone does);
* ``{"frame": 45, "text": "add an obstacle"}``: a typed command (the grammar's phrases);
* ``{"frame": 45, "command": {"action": "add_obstacle"}}``: a command dict as the
  ``recognize`` CLI prints it.

Recordings are recognized with ``"engine"`` (default: pocketsphinx for English, vosk otherwise)
in ``"language"`` (default "en"); ``"model"`` is a vosk model folder, relative to the script.

Example (the full default script is ``demo/script.json``)::

    {
      "frames": 300,
      "ground": {"size": 24, "ramp": {"at": [3, 1], "width": 5, "length": 8, "height": 0.6}},
      "characters": [{"name": "Character 1", "at": [-6, -7.5]}],
      "targets": [{"name": "Target", "at": [3, 3.5]}],
      "obstacles": [{"name": "Crate", "at": [-1.5, -1], "size": [4, 1], "angle": 17}],
      "commands": [{"frame": 1, "text": "go to the target"}]
    }

:func:`load_script` checks everything before anything is built: JSON syntax, unknown keys,
types, positions outside the ground (the planning grid), unknown commands, missing WAV files,
commands that name characters or objects the scene does not have, zero characters. Each
problem raises :class:`ScriptError` naming the file and line.
"""
from __future__ import annotations

import bisect
import json
import re
import wave
from dataclasses import dataclass, field
from pathlib import Path

from .commands import validate_command
from .errors import VoiceAnimError
from .limits import (
    MAX_SCRIPT_BYTES,
    MAX_SCRIPT_CHARACTERS,
    MAX_SCRIPT_COMMANDS,
    MAX_SCRIPT_DEPTH,
    MAX_SCRIPT_OBJECTS,
    check,
)
from .voice.grammar import load_grammar
from .voice.sources import wav_problem

__all__ = ["ScriptError", "DemoScript", "ScriptCommand", "Placed", "Box", "Ramp",
           "load_script", "parse_script"]


class ScriptError(VoiceAnimError):
    """A script could not be used; ``path`` and ``line`` locate the problem."""

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        self.path, self.line, self.message = path, line, message
        where = f"{path}, line {line}: " if path and line else (f"{path}: " if path else "")
        super().__init__(where + message)


@dataclass
class Ramp:
    at: tuple[float, float] = (3.0, 1.0)
    width: float = 5.0      # across (x)
    length: float = 8.0     # along (y), rising over the first half to a plateau
    height: float = 0.6


@dataclass
class Placed:
    name: str
    at: tuple[float, float]
    line: int = 0


@dataclass
class Box(Placed):
    size: tuple[float, float] = (1.0, 1.0)
    angle: float = 0.0      # degrees about Z
    height: float = 1.2


@dataclass
class ScriptCommand:
    frame: int
    line: int
    wav: Path | None = None
    text: str | None = None
    command: dict | None = None    # parsed from "text" or given; None for a "wav" alone


@dataclass
class DemoScript:
    path: str
    frames: int = 300
    fps: int = 30
    language: str = "en"
    engine: str = ""               # "" = the language's default engine
    model: Path | None = None      # vosk model folder (None: the one installed for the language)
    ground_size: float = 24.0
    cell_size: float = 0.25
    ramp: Ramp | None = None
    characters: list[Placed] = field(default_factory=list)
    targets: list[Placed] = field(default_factory=list)
    obstacles: list[Box] = field(default_factory=list)
    commands: list[ScriptCommand] = field(default_factory=list)

    def names(self) -> list[str]:
        """Object names commands may use ("go to <name>")."""
        return [p.name for p in self.targets + self.obstacles + self.characters]

    def inside(self, xy, margin: float = 0.0) -> bool:
        half = self.ground_size / 2.0 - margin
        return abs(xy[0]) <= half and abs(xy[1]) <= half


# --- JSON with line numbers ----------------------------------------------------------------

class _Obj(dict):
    """A JSON object that knows the line of each key."""

    def __init__(self):
        super().__init__()
        self.key_lines = {}


class _Arr(list):
    """A JSON array that knows the line of each item."""

    def __init__(self):
        super().__init__()
        self.item_lines = []


_WS = re.compile(r"[ \t\n\r]*")


def _with_lines(text: str):
    """Parse valid JSON text into dicts/lists that remember the line of every key and item."""
    starts = [0] + [m.end() for m in re.finditer("\n", text)]
    decoder = json.JSONDecoder()

    def line_of(i):
        return bisect.bisect_right(starts, i)

    def ws(i):
        return _WS.match(text, i).end()

    def value(i):
        i = ws(i)
        ch = text[i]
        if ch == "{":
            obj = _Obj()
            i = ws(i + 1)
            if text[i] == "}":
                return obj, i + 1
            while True:
                i = ws(i)
                key_line = line_of(i)
                key, i = decoder.raw_decode(text, i)
                i = ws(i) + 1                      # ':'
                obj[key], i = value(i)
                obj.key_lines[key] = key_line
                i = ws(i)
                if text[i] == "}":
                    return obj, i + 1
                i += 1                             # ','
        if ch == "[":
            arr = _Arr()
            i = ws(i + 1)
            if text[i] == "]":
                return arr, i + 1
            while True:
                i = ws(i)
                arr.item_lines.append(line_of(i))
                item, i = value(i)
                arr.append(item)
                i = ws(i)
                if text[i] == "]":
                    return arr, i + 1
                i += 1
        return decoder.raw_decode(text, i)

    return value(0)[0]


# --- checking ------------------------------------------------------------------------------

TOP_KEYS = {"frames", "fps", "language", "engine", "model", "ground", "cell_size", "characters",
            "targets", "obstacles", "commands", "description"}
GROUND_KEYS = {"size", "ramp"}
RAMP_KEYS = {"at", "width", "length", "height"}
PLACED_KEYS = {"name", "at"}
BOX_KEYS = PLACED_KEYS | {"size", "angle", "height"}
COMMAND_KEYS = {"frame", "wav", "text", "command", "note"}


class _Checker:
    def __init__(self, path: str):
        self.path = path

    def fail(self, message: str, line: int | None):
        raise ScriptError(message, self.path, line)

    def keys(self, obj, allowed: set, what: str, line: int):
        if not isinstance(obj, dict):
            self.fail(f"{what} must be an object {{...}}, got {json.dumps(obj)}", line)
        for key in obj:
            if key not in allowed:
                self.fail(f"unknown key {key!r} in {what}; expected one of "
                          f"{', '.join(sorted(allowed))}", obj.key_lines.get(key, line))

    def number(self, obj, key, default, what, lo=None, hi=None, integer=False):
        if key not in obj:
            return default
        v, line = obj[key], obj.key_lines[key]
        ok = isinstance(v, int) if integer else isinstance(v, (int, float))
        if not ok or isinstance(v, bool):
            self.fail(f"{what} {key!r} must be {'an integer' if integer else 'a number'}, "
                      f"got {json.dumps(v)}", line)
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.fail(f"{what} {key!r} = {v} is outside {lo}..{hi}", line)
        return v

    def point(self, obj, key, what, line, default=None):
        if key not in obj:
            if default is not None:
                return default
            self.fail(f"{what} needs {key!r}: [x, y] in metres", line)
        v = obj[key]
        if not (isinstance(v, list) and len(v) == 2
                and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
            self.fail(f"{what} {key!r} must be [x, y] (two numbers), got {json.dumps(v)}",
                      obj.key_lines[key])
        return float(v[0]), float(v[1])

    def name(self, obj, what, line, taken: dict):
        v = obj.get("name")
        if not isinstance(v, str) or not v.strip():
            self.fail(f"{what} needs a \"name\" (text)", obj.key_lines.get("name", line))
        v = v.strip()
        if v in taken:
            self.fail(f"{what} name {v!r} is used twice (first on line {taken[v]})",
                      obj.key_lines.get("name", line))
        taken[v] = line
        return v

    def array(self, top, key):
        if key not in top:
            return _Arr()
        v = top[key]
        if not isinstance(v, list):
            self.fail(f"{key!r} must be a list [...], got {json.dumps(v)[:40]}", top.key_lines[key])
        return v


def parse_script(text: str, path: str = "<script>", *, grammar=None, clips=(),
                 check_files: bool = True) -> DemoScript:
    """Check a script's text and return it as a :class:`DemoScript` (see the module doc).

    ``grammar`` parses the typed commands (default: the script language's grammar); ``clips``
    are extra clip keywords it accepts; with ``check_files`` off, WAV and model paths are not
    looked at. Raises :class:`ScriptError` naming ``path`` and the line of the first problem.
    """
    check("script size (characters)", len(text), MAX_SCRIPT_BYTES, ScriptError, path=path)
    _check_nesting(text, path)
    try:
        json.loads(text)
    except RecursionError:
        raise ScriptError(f"nested deeper than {MAX_SCRIPT_DEPTH} levels", path) from None
    except ValueError as err:
        line = getattr(err, "lineno", None)
        raise ScriptError(f"not valid JSON: {getattr(err, 'msg', err)} "
                          f"(column {getattr(err, 'colno', '?')})", path, line) from None
    top = _with_lines(text)
    c = _Checker(path)
    c.keys(top, TOP_KEYS, "the script", 1)
    base = Path(path).parent if path != "<script>" else Path(".")
    script = DemoScript(path=path)
    _check_settings(c, top, script, base, check_files)
    _check_ground(c, top, script)
    _check_scene_objects(c, top, script)
    if grammar is None:
        grammar = load_grammar(script.language)
    _check_commands(c, top, script, base, grammar, clips, check_files)
    return script


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')


def _check_nesting(text: str, path: str) -> None:
    """ScriptError, with the line, when brackets nest deeper than MAX_SCRIPT_DEPTH (checked in
    one pass before parsing, so deep input never reaches a recursive parser)."""
    depth = 0
    bare = _STRING.sub(lambda m: " " * (m.end() - m.start()) if "\n" not in m.group()
                       else m.group(), text)
    for i, ch in enumerate(bare):
        if ch in "[{":
            depth += 1
            if depth > MAX_SCRIPT_DEPTH:
                raise ScriptError(f"nesting depth = {depth} is over the limit of "
                                  f"{MAX_SCRIPT_DEPTH}", path, text.count("\n", 0, i) + 1)
        elif ch in "]}":
            depth -= 1


def _check_settings(c: _Checker, top, script: DemoScript, base: Path, check_files: bool) -> None:
    """The top-level numbers and the recognizer settings."""
    script.frames = c.number(top, "frames", 300, "the script", 1, 100000, integer=True)
    script.fps = c.number(top, "fps", 30, "the script", 1, 240, integer=True)
    script.cell_size = float(c.number(top, "cell_size", 0.25, "the script", 0.05, 2.0))
    lang = top.get("language", "en")
    if not isinstance(lang, str) or not lang:
        c.fail(f"'language' must be a language code such as \"en\", got {json.dumps(lang)}",
               top.key_lines.get("language"))
    script.language = lang
    engine = top.get("engine", "")
    if engine not in ("", "pocketsphinx", "vosk"):
        c.fail(f"'engine' must be \"pocketsphinx\" or \"vosk\", got {json.dumps(engine)}",
               top.key_lines.get("engine"))
    script.engine = engine
    if "model" in top:
        model = top["model"]
        if not isinstance(model, str) or not model:
            c.fail(f"'model' must be a vosk model folder, got {json.dumps(model)}",
                   top.key_lines["model"])
        script.model = (base / model) if not Path(model).is_absolute() else Path(model)
        if check_files and not script.model.is_dir():
            c.fail(f"model folder not found: {script.model}", top.key_lines["model"])


def _check_ground(c: _Checker, top, script: DemoScript) -> None:
    """``"ground"``: its size and the optional ramp."""
    ground = top.get("ground", _Obj())
    gline = top.key_lines.get("ground", 1)
    if not isinstance(ground, _Obj):
        c.fail(f"'ground' must be an object {{...}}, got {json.dumps(ground)}", gline)
    c.keys(ground, GROUND_KEYS, "'ground'", gline)
    script.ground_size = float(c.number(ground, "size", 24.0, "'ground'", 2.0, 500.0))
    if "ramp" in ground and ground["ramp"] is not None:
        ramp, rline = ground["ramp"], ground.key_lines["ramp"]
        c.keys(ramp, RAMP_KEYS, "'ramp'", rline)
        script.ramp = Ramp(at=c.point(ramp, "at", "'ramp'", rline, default=(3.0, 1.0)),
                           width=float(c.number(ramp, "width", 5.0, "'ramp'", 0.5, 500.0)),
                           length=float(c.number(ramp, "length", 8.0, "'ramp'", 0.5, 500.0)),
                           height=float(c.number(ramp, "height", 0.6, "'ramp'", -5.0, 5.0)))


def _check_scene_objects(c: _Checker, top, script: DemoScript) -> None:
    """``"characters"`` (at least one), ``"targets"`` and ``"obstacles"``; names are unique."""
    taken: dict[str, int] = {}
    script.characters = _check_placed(c, top, script, "characters", "character", taken)
    if not script.characters:
        c.fail("the script has no characters: add at least one to \"characters\", e.g. "
               "[{\"name\": \"Character 1\", \"at\": [0, 0]}]", top.key_lines.get("characters", 1))
    script.targets = _check_placed(c, top, script, "targets", "target", taken)
    script.obstacles = _check_placed(c, top, script, "obstacles", "obstacle", taken)


def _check_placed(c: _Checker, top, script: DemoScript, key: str, kind: str,
                  taken: dict) -> list:
    """The items of one list of named objects on the ground (obstacles are :class:`Box` es)."""
    is_box = kind == "obstacle"
    arr = c.array(top, key)
    bound = MAX_SCRIPT_CHARACTERS if kind == "character" else MAX_SCRIPT_OBJECTS
    check(f"number of {key}", len(arr) + (0 if kind == "character" else
                                          len(script.targets) + len(script.obstacles)),
          bound, ScriptError, path=c.path, line=top.key_lines.get(key, 1))
    half = script.ground_size / 2.0
    out = []
    for item, line in zip(arr, arr.item_lines, strict=True):
        c.keys(item, BOX_KEYS if is_box else PLACED_KEYS, kind, line)
        name = c.name(item, kind, line, taken)
        at = c.point(item, "at", f"{kind} {name!r}", line)
        if not script.inside(at):
            c.fail(f"{kind} {name!r} at ({at[0]:g}, {at[1]:g}) is outside the ground "
                   f"(the planning grid is {script.ground_size:g} m square, "
                   f"x and y within +-{half:g})", item.key_lines.get("at", line))
        out.append(_check_box(c, item, kind, name, at, line) if is_box
                   else Placed(name=name, at=at, line=line))
    return out


def _check_box(c: _Checker, item, kind: str, name: str, at, line: int) -> Box:
    size = c.point(item, "size", f"{kind} on line {line}", line, default=(1.0, 1.0))
    if min(size) <= 0:
        c.fail(f"{kind} {name!r} size must be positive, got {list(size)}",
               item.key_lines.get("size", line))
    return Box(name=name, at=at, line=line, size=size,
               angle=float(c.number(item, "angle", 0.0, f"{kind} {name!r}")),
               height=float(c.number(item, "height", 1.2, f"{kind} {name!r}", 0.01, 100.0)))


def _check_commands(c: _Checker, top, script: DemoScript, base: Path, grammar, clips,
                    check_files: bool) -> None:
    """``"commands"``: each at a frame in range, with one source, naming what the scene has."""
    names = script.names()
    arr = c.array(top, "commands")
    check("number of commands", len(arr), MAX_SCRIPT_COMMANDS, ScriptError, path=c.path,
          line=top.key_lines.get("commands", 1))
    for item, line in zip(arr, arr.item_lines, strict=True):
        c.keys(item, COMMAND_KEYS, "a command", line)
        if "frame" not in item:
            c.fail("a command needs \"frame\": the frame it is given at", line)
        frame = c.number(item, "frame", 1, "command", 1, script.frames, integer=True)
        given = [k for k in ("wav", "text", "command") if k in item]
        if not given or given == ["text", "command"] or ("command" in given and len(given) > 1):
            c.fail("a command needs exactly one of \"wav\" (a recording, optionally with the "
                   "\"text\" to type if it is not recognized), \"text\" (typed) or \"command\" "
                   "(a command dict)", line)
        cmd = ScriptCommand(frame=frame, line=line)
        if "wav" in item:
            cmd.wav = _check_wav(c, item, base, check_files)
        if "text" in item:
            cmd.text, cmd.command = _check_text(c, item, grammar, names, clips)
        if "command" in item:
            try:
                cmd.command = validate_command(item["command"])
            except VoiceAnimError as err:
                c.fail(str(err), item.key_lines["command"])
        if cmd.command is not None:
            _check_refs(c, script, cmd, item)
        script.commands.append(cmd)


def _check_wav(c: _Checker, item, base: Path, check_files: bool) -> Path:
    wav = item["wav"]
    if not isinstance(wav, str) or not wav:
        c.fail(f"\"wav\" must be a file path, got {json.dumps(wav)}", item.key_lines["wav"])
    path = (base / wav) if not Path(wav).is_absolute() else Path(wav)
    if check_files and not path.is_file():
        c.fail(f"WAV file not found: {path}", item.key_lines["wav"])
    if check_files:
        problem = _wav_problem(path)
        if problem:
            c.fail(f"{path}: {problem}", item.key_lines["wav"])
    return path


def _check_text(c: _Checker, item, grammar, names, clips) -> tuple[str, dict]:
    text_ = item["text"]
    if not isinstance(text_, str):
        c.fail(f"\"text\" must be text, got {json.dumps(text_)}", item.key_lines["text"])
    command = grammar.parse(text_, names=names, clips=clips, loose=True)
    if command is None:
        c.fail(f"{text_!r} is not a command; try e.g. \"walk\", \"go to the target\", "
               f"\"add an obstacle\", \"select character two\", \"run\", \"stop\"",
               item.key_lines["text"])
    return text_, command


def _wav_problem(path: Path) -> str:
    """Why ``path`` is no usable WAV recording ("" when it is one)."""
    try:
        with wave.open(str(path), "rb") as w:
            if w.getsampwidth() != 2 or w.getnframes() == 0:
                return (f"needs 16-bit PCM audio with some samples (has {8 * w.getsampwidth()}-bit, "
                        f"{w.getnframes()} frames); convert it with `sox {path} -r 16000 -c 1 "
                        f"-b 16 out.wav`")
    except (wave.Error, EOFError, OSError, ValueError, OverflowError, RuntimeError) as err:
        return (f"not a readable PCM WAV file ({err}); convert it with "
                f"`sox {path} -r 16000 -c 1 -b 16 out.wav`")
    problem = wav_problem(path)  # reads the samples as the run will (rate, truncation, length)
    return problem.removeprefix(f"{path}: ")


def _check_refs(c: _Checker, script: DemoScript, cmd: ScriptCommand, item) -> None:
    """Commands that name characters or objects the script's scene has not got."""
    command = cmd.command
    line = item.key_lines.get("command", item.key_lines.get("text", cmd.line))
    action = command.get("action")
    n = len(script.characters)
    if action in ("select", "follow") and command.get("character") != "all":
        number = command.get("character")
        if isinstance(number, int) and not 1 <= number <= n:
            c.fail(f"{action} character {number}: the script has {n} character(s)", line)
    if action == "go_to":
        target = command.get("target")
        if target == "target":
            if not any(p.name == "Target" for p in script.targets):
                c.fail("\"go to the target\" needs a target named \"Target\" in \"targets\"", line)
        elif target not in script.names():
            c.fail(f"go to {target!r}: the scene has no such object; it has "
                   f"{', '.join(script.names()) or 'none'}", line)


def load_script(path, **kwargs) -> DemoScript:
    """Read and check a script file (see :func:`parse_script`)."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_SCRIPT_BYTES:
            check("script size (bytes)", p.stat().st_size, MAX_SCRIPT_BYTES, ScriptError, path=str(p))
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScriptError("script file not found", str(p)) from None
    except UnicodeDecodeError as err:
        hint = (" (it is UTF-16 text: save it as UTF-8)"
                if p.read_bytes()[:2] in (b"\xff\xfe", b"\xfe\xff") else "; save it as UTF-8")
        raise ScriptError(f"cannot read the script: {err}{hint}", str(p)) from None
    except OSError as err:
        raise ScriptError(f"cannot read the script: {err.strerror or err}", str(p)) from None
    return parse_script(text, str(p), **kwargs)
