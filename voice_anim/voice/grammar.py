"""Command grammars: phrase templates with slots, loaded from ``grammars/<lang>.json``.

A grammar maps spoken phrases onto the command dicts shared with the planner and the CLI
(``{"action": "turn", "direction": "left"}``..., listed in ``grammars/README.md``). It serves
two clients with one table:

* recognizers, which need the closed list of phrases to restrict decoding to
  (:meth:`Grammar.phrases`, :meth:`Grammar.words`);
* the parser, which turns recognized or typed text back into a command (:meth:`Grammar.parse`).

Names of scene objects and of motion-library clips are only known at run time; they join the
``{name}`` and ``{clip}`` slots through the ``names=`` / ``clips=`` arguments, so "go to the
cube" works once the scene holds an object called "Cube". The file format is documented in
``grammars/README.md``. The idea comes from command-and-control grammars (SAPI XML): a small
closed language is what makes offline recognition reliable, and the keyword is what gets stored.
"""
from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from ..errors import SpeechError

#: grammars/ sits next to the voice_anim package, at the extension root.
GRAMMARS_DIR = Path(__file__).resolve().parents[2] / "grammars"

#: Tokens recognizers emit for speech outside the vocabulary: a command never contains them.
UNKNOWN_TOKENS = frozenset({"[unk]", "<unk>"})

_SLOT_RE = re.compile(r"\{(\w+)\}")
_EN_DIGITS = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine"]


def _tokens(text: str) -> list[str]:
    """Lower-case words of ``text``; punctuation splits words, ``[unk]`` survives."""
    out = []
    for raw in text.lower().split():
        if raw in UNKNOWN_TOKENS:
            out.append(raw)
            continue
        out += [t for t in re.split(r"[^\w']+", raw) if t]
    return out


def spoken_form(name: str, lang: str = "en") -> str:
    """How a user says a Blender name: "TreeBig.002" -> "tree big two".

    CamelCase, ``_``, ``.`` and ``-`` split words; a number group becomes number words (English)
    or stays digits (others). Returns "" for a name with no speakable part.
    """
    text = re.sub(r"([a-z])([A-Z])", r"\1 \2", name)
    text = re.sub(r"([A-Za-z])(\d)|(\d)([A-Za-z])", lambda m: " ".join(g for g in m.groups() if g), text)
    words = []
    for tok in re.split(r"[\s_.\-]+", text.strip()):
        if not tok:
            continue
        if tok.isdigit():
            if lang != "en":
                words.append(str(int(tok)))
                continue
            value = int(tok)
            if value == 0 and len(tok) > 1:
                continue  # "Cube.000": a suffix nobody says
            words += [_EN_DIGITS[int(d)] for d in str(value)]
        else:
            words.append(tok.lower())
    return " ".join(words)


@dataclass
class Grammar:
    """One language's command grammar. Build it with :func:`load_grammar`."""

    lang: str
    commands: list[dict]                       # [{"command": {...}, "phrases": [...]}, ...]
    slots: dict[str, dict[str, object]]        # slot -> {spoken words: value}
    fillers: frozenset[str] = frozenset()      # words the text parser ignores ("please")
    synonyms: dict[str, str] = field(default_factory=dict)   # token -> canonical token
    runtime_slots: dict[str, str] = field(default_factory=dict)  # slot -> "names" | "clips"
    garbage_words: list[str] = field(default_factory=list)   # filler vocabulary for rejection
    pronunciations: dict[str, list[str]] = field(default_factory=dict)  # extra ARPAbet variants
    path: str | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    # -- runtime names -------------------------------------------------------------------
    def _slot_values(self, names: Iterable[str], clips: Iterable[str]) -> dict[str, dict[str, object]]:
        values = {slot: dict(v) for slot, v in self.slots.items()}
        for slot, kind in self.runtime_slots.items():
            extra = names if kind == "names" else clips
            table = values.setdefault(slot, {})
            for original in extra:
                spoken = self.normalize(spoken_form(original, self.lang))
                if spoken and spoken not in table:
                    table[spoken] = original
        return values

    def table(self, names: Iterable[str] = (), clips: Iterable[str] = ()) -> dict[str, dict]:
        """Every concrete phrase (normalized) -> its command dict, runtime names included."""
        key = (tuple(names), tuple(clips))
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        values = self._slot_values(*key)
        table: dict[str, dict] = {}
        for entry in self.commands:
            for template in entry["phrases"]:
                slots = _SLOT_RE.findall(template)
                choices = [list(values.get(s, {}).items()) for s in slots]
                for combo in itertools.product(*choices):
                    text = template
                    filled = dict(zip(slots, (v for _, v in combo), strict=True))
                    for slot, (spoken, _) in zip(slots, combo, strict=True):
                        text = text.replace("{" + slot + "}", spoken, 1)
                    phrase = self.normalize(text)
                    if not phrase or phrase in table:
                        continue  # first definition wins (e.g. "go to the target")
                    table[phrase] = _fill(entry["command"], filled)
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[key] = table
        return table

    # -- API for recognizers -------------------------------------------------------------
    def phrases(self, extra_names: Iterable[str] = (), clips: Iterable[str] = ()) -> list[str]:
        """The closed phrase list a recognizer is restricted to (sorted, no duplicates)."""
        return sorted(self.table(extra_names, clips))

    def words(self, extra_names: Iterable[str] = (), clips: Iterable[str] = ()) -> set[str]:
        """Every word of every phrase: what the recognizer's vocabulary must contain."""
        return {w for p in self.phrases(extra_names, clips) for w in p.split()}

    def garbage(self, extra_names: Iterable[str] = (), clips: Iterable[str] = ()) -> list[str]:
        """Common non-command words a recognizer may decode instead of a command (garbage model).

        Words of the grammar itself are left out, so a garbage word in a hypothesis always
        means "this was not a command".
        """
        words = self.words(extra_names, clips)
        # a garbage word that starts a command word ("slow" / "slower") would steal it
        return [w for w in self.garbage_words
                if w not in words and not any(c.startswith(w) or w.startswith(c) for c in words
                                              if min(len(c), len(w)) >= 3)]

    def with_attention(self, word: str) -> "Grammar":
        """This grammar with every phrase preceded by the attention word ("blender walk"):
        continuous listening can require it, so speech not addressed to Blender fires nothing.
        "" returns the grammar itself."""
        if any(t in self.fillers for t in _tokens(word)):
            raise SpeechError(f"attention word {word!r} is a filler word the parser ignores; "
                              f"choose another word in the Voice Anim preferences")
        word = self.normalize(word)
        if not word:
            return self
        commands = [{"command": e["command"], "phrases": [f"{word} {p}" for p in e["phrases"]]}
                    for e in self.commands]
        return Grammar(lang=self.lang, commands=commands, slots=self.slots, fillers=self.fillers,
                       synonyms=self.synonyms, runtime_slots=self.runtime_slots,
                       garbage_words=[w for w in self.garbage_words if w not in word.split()],
                       pronunciations=self.pronunciations, path=self.path)

    # -- parsing -------------------------------------------------------------------------
    def normalize(self, text: str) -> str:
        """Lower-case, strip punctuation, map synonyms, drop filler words."""
        toks = []
        for tok in _tokens(text):
            tok = self.synonyms.get(tok, tok)
            if tok in self.fillers:
                continue
            toks += tok.split()
        return " ".join(toks)

    def parse(self, text: str, names: Iterable[str] = (), clips: Iterable[str] = (),
              loose: bool = False, min_coverage: float = 0.0) -> dict | None:
        """The command ``text`` says, or None when it is not a command.

        Strict by default: the whole text (fillers aside) must be one phrase, which is what a
        recognizer's output is checked with, so "walk the dog" never walks. ``loose=True`` is
        for typed text: the longest phrase found as a run of words inside the text wins, when
        exactly one command has that length ("could you turn left" -> turn left).
        ``min_coverage`` (loose only): the phrase must cover at least this share of the words,
        so a recognizer's stray insertion ("왼쪽 돌아 가") passes but a sentence does not.
        """
        norm = self.normalize(text)
        if not norm:
            return None
        if UNKNOWN_TOKENS.intersection(norm.split()):
            return None
        table = self.table(names, clips)
        cmd = table.get(norm)
        if cmd is not None or not loose:
            return dict(cmd) if cmd is not None else None
        padded = f" {norm} "
        best_len, found = 0, []
        for phrase, command in table.items():
            if f" {phrase} " in padded:
                n = len(phrase.split())
                if n > best_len:
                    best_len, found = n, [command]
                elif n == best_len and command not in found:
                    found.append(command)
        if len(found) != 1 or best_len < min_coverage * len(norm.split()):
            return None
        return dict(found[0])


def _fill(command: dict, values: dict[str, object]) -> dict:
    out = {}
    for key, val in command.items():
        m = _SLOT_RE.fullmatch(val) if isinstance(val, str) else None
        out[key] = values[m.group(1)] if m else val
    return out


def available_languages(grammars_dir: str | Path | None = None) -> list[str]:
    """Language codes with a grammar file, e.g. ["en", "ko"]."""
    folder = Path(grammars_dir) if grammars_dir else GRAMMARS_DIR
    return sorted(p.stem for p in folder.glob("*.json"))


def load_grammar(lang: str, grammars_dir: str | Path | None = None) -> Grammar:
    """Read ``<grammars_dir>/<lang>.json`` (default: the extension's ``grammars/`` folder)."""
    folder = Path(grammars_dir) if grammars_dir else GRAMMARS_DIR
    path = folder / f"{lang}.json"
    if not path.is_file():
        have = ", ".join(available_languages(folder)) or "none"
        raise SpeechError(f"no grammar for language {lang!r}: {path} does not exist "
                          f"(available: {have}); add a grammar file or pick another language")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise SpeechError(f"{path}: cannot read grammar: {err}; fix the JSON") from err
    try:
        commands = data["commands"]
        slots = data.get("slots", {})
        for i, entry in enumerate(commands):
            if "action" not in entry["command"] or not entry["phrases"]:
                raise KeyError(f"commands[{i}] needs 'command.action' and 'phrases'")
            for template in entry["phrases"]:
                for slot in _SLOT_RE.findall(template):
                    if slot not in slots and slot not in data.get("runtime_slots", {}):
                        raise KeyError(f"commands[{i}] phrase {template!r} uses undefined slot {{{slot}}}")
    except (KeyError, TypeError) as err:
        raise SpeechError(f"{path}: invalid grammar: {err}; see grammars/README.md") from err
    return Grammar(
        lang=data.get("lang", lang),
        commands=commands,
        slots={k: dict(v) for k, v in slots.items()},
        fillers=frozenset(data.get("fillers", ())),
        synonyms=dict(data.get("synonyms", {})),
        runtime_slots=dict(data.get("runtime_slots", {})),
        garbage_words=[str(w).lower() for w in data.get("garbage", ())],
        pronunciations={k.lower(): list(v) for k, v in data.get("pronunciations", {}).items()},
        path=str(path),
    )
