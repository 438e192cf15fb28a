"""Mandarin text to syllables: characters or pinyin -> (initial, final, tone), pauses.

The synthesizer's front end. It accepts either

* **Chinese characters** (simplified or traditional), read with pypinyin's
  phrase dictionary so that polyphones follow their word (``重庆`` -> chong2
  qing4); or
* **pinyin**, with tone digits (``"zhong1 guo2"``, ``"zhong1guo2"``), with tone
  marks (``"zhōng guó"``) or without tones (``"zhong guo"``, ``"zhong'guo"``).
  Toneless pinyin must separate its syllables with spaces or apostrophes:
  ``"zhongguo"`` is not split, because toneless pinyin is ambiguous in general
  (``xian`` is one syllable, ``xi'an`` two; ``fangan`` is fang'an or fan'gan).
  ``ü`` may be written ``ü``, ``v`` or ``u:``. A tone digit 0 or 5 is the neutral
  tone.

The text is in character mode when it holds at least one Han character, in
pinyin mode otherwise. Each syllable is split into initial and final with
pypinyin's ``strict=True`` analysis (``to_initials`` / ``to_finals``), which is the
phonological one: ``y`` and ``w`` are spellings of the medials, not initials
(``yu`` -> zero initial + ``v``, ``wo`` -> ``uo``), ``ü`` is written ``v``
(``ju`` -> ``j`` + ``v``) and the contracted finals are expanded (``liu`` ->
``iou``, ``dui`` -> ``uei``, ``lun`` -> ``uen``). ``strict=False`` is not used: it
would make ``y``/``w`` initials and spell ``ü`` as ``u`` after j, q, x, y, which
mislabels the lip rounding. The syllabic nasals (``m``, ``n``, ``ng``, ``hm``,
``hng``) get the finals ``m``, ``n``, ``ng``.

Punctuation is a pause: comma-like marks (``，、,;；:：—`` ...) a short pause,
sentence ends (``。.!！?？…``) a long one (durations in
:mod:`lipcal.synth.timing`). Brackets and quotation marks are ignored, as are
whitespace and apostrophes. Consecutive marks make one pause (the longest);
pauses before the first and after the last syllable are dropped (the lead-in and
lead-out silences take their place).

Everything else is a :class:`~lipcal.errors.TextError` naming the offending
character or word and what to do: empty text, text with only punctuation, Latin
words or digits inside Chinese text, Han characters pypinyin has no reading for,
pinyin tokens that are not Mandarin syllables.

Examples
--------
>>> units = syllabify("中国科大。")
>>> [(u.initial, u.final, u.pinyin) for u in units]
[('zh', 'ong', 'zhong1'), ('g', 'uo', 'guo2'), ('k', 'e', 'ke1'), ('d', 'a', 'da4')]
>>> [u.pinyin if isinstance(u, Syllable) else u.kind for u in syllabify("八百，标兵")]
['ba1', 'bai3', 'short', 'biao1', 'bing1']
>>> [(u.initial, u.final) for u in syllabify("yu3 wo'nü")]
[('', 'v'), ('', 'uo'), ('n', 'v')]
>>> syllabify("zhongguo")
Traceback (most recent call last):
...
lipcal.errors.TextError: 'zhongguo' is not a pinyin syllable; separate toneless syllables with spaces or ...
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from functools import lru_cache

from ..errors import TextError

__all__ = ["Syllable", "Pause", "syllabify", "syllables_only", "SHORT_PAUSE_MARKS", "LONG_PAUSE_MARKS"]

LONG_PAUSE_MARKS = frozenset("。．.!！?？…‥｡")
"""Sentence-ending marks: a long pause."""

SHORT_PAUSE_MARKS = frozenset(",，、;；:：—–-~～·・|｜/")
"""Clause marks: a short pause. Any other punctuation (category P*) that is not a
bracket or quotation mark also counts as short."""

_IGNORED = frozenset("'’‘`")  # apostrophes: syllable separators, no pause


@dataclass(frozen=True)
class Syllable:
    """One spoken syllable.

    Attributes
    ----------
    text : str
        The character, or the pinyin token as written.
    pinyin : str
        Normalised pinyin with ``v`` for ü and a tone digit 1-5 (5 = neutral);
        without a digit when the input was toneless pinyin.
    initial : str
        Initial (``""`` for the zero initial).
    final : str
        Final, pypinyin's strict spelling (``v`` for ü, ``iou``, ``uei``, ``uen``).
    tone : int or None
        1-5, or None for toneless pinyin input.
    """

    text: str
    pinyin: str
    initial: str
    final: str
    tone: int | None


@dataclass(frozen=True)
class Pause:
    """A pause at punctuation.

    Attributes
    ----------
    text : str
        The punctuation mark(s).
    kind : str
        ``"short"`` or ``"long"``.
    """

    text: str
    kind: str


# ----------------------------------------------------------- pypinyin data
@lru_cache(maxsize=1)
def _valid_syllables():
    """Every toneless Mandarin syllable pypinyin's character dictionary uses."""
    from pypinyin.constants import PINYIN_DICT
    from pypinyin.contrib.tone_convert import to_normal

    out = set()
    for readings in PINYIN_DICT.values():
        for p in readings.split(","):
            out.add(to_normal(p).replace("ü", "v"))
    return frozenset(out)


def _has_reading(ch):
    from pypinyin.constants import PINYIN_DICT

    return ord(ch) in PINYIN_DICT


def _is_han(ch):
    return unicodedata.name(ch, "").startswith("CJK") and unicodedata.category(ch) == "Lo"


def _hanlike(ch):
    """A Han character (or another letter pypinyin can read, such as 〇)."""
    return _is_han(ch) or (not ch.isascii() and unicodedata.category(ch) == "Lo" and _has_reading(ch))


_SYLLABIC_NASALS = {"m": ("", "m"), "n": ("", "n"), "ng": ("", "ng"), "hm": ("h", "m"),
                    "hng": ("h", "ng"), "r": ("", "er")}


def _split(normal):
    """(initial, final) of a toneless syllable ``normal`` (ü as v)."""
    from pypinyin.contrib.tone_convert import to_finals, to_initials

    if normal in _SYLLABIC_NASALS:
        return _SYLLABIC_NASALS[normal]
    initial = to_initials(normal, strict=True)
    final = to_finals(normal, strict=True).replace("ü", "v")
    if not final:  # defensive: any other final-less reading is a syllabic nasal
        return "", normal[len(initial):] or normal
    return initial, final


# ---------------------------------------------------------------- parsing
def _pause_kind(ch):
    """'long', 'short', None (ignored) or False (not punctuation)."""
    if ch in LONG_PAUSE_MARKS:
        return "long"
    if ch in SHORT_PAUSE_MARKS:
        return "short"
    if ch in _IGNORED or ch.isspace():
        return None
    cat = unicodedata.category(ch)
    if cat in ("Ps", "Pe", "Pi", "Pf") or ch in "\"“”«»「」『』《》〈〉【】（）()[]{}":
        return None
    if cat.startswith("P"):
        return "short"
    return False


def _describe(ch):
    name = unicodedata.name(ch, f"U+{ord(ch):04X}")
    return f"{ch!r} ({name})"


def _char_mode(text):
    """Syllables and pauses of text holding Han characters."""
    from pypinyin import Style, lazy_pinyin

    items = []  # ("han", run) | ("pause", kind, ch)
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if _hanlike(ch):
            if not _has_reading(ch):
                raise TextError(f"character {_describe(ch)} has no pinyin reading known to pypinyin; "
                                "replace it with a common character or give the text as pinyin")
            j = i
            while j < n and _hanlike(text[j]) and _has_reading(text[j]):
                j += 1
            items.append(("han", text[i:j]))
            i = j
            continue
        kind = _pause_kind(ch)
        if kind is None:
            i += 1
            continue
        if kind:
            items.append(("pause", kind, ch))
            i += 1
            continue
        if ch.isascii() and ch.isalpha():
            j = i
            while j < n and text[j].isascii() and text[j].isalnum():
                j += 1
            raise TextError(f"Latin word {text[i:j]!r} in Chinese text; write it in Chinese characters, "
                            "or give the whole text as pinyin")
        if ch.isdigit():
            j = i
            while j < n and text[j].isdigit():
                j += 1
            raise TextError(f"number {text[i:j]!r} in Chinese text; write numbers in characters "
                            "(e.g. 三 for 3)")
        raise TextError(f"cannot read {_describe(ch)}: not a Chinese character or punctuation; "
                        "remove it or replace it")
    out = []
    for item in items:
        if item[0] == "pause":
            out.append(Pause(item[2], item[1]))
            continue
        run = item[1]
        readings = lazy_pinyin(run, style=Style.TONE3, neutral_tone_with_five=True,
                               errors=lambda s: ["?"] * len(s))
        if len(readings) != len(run):  # pypinyin returns one reading per character; check anyway
            readings = [lazy_pinyin(c, style=Style.TONE3, neutral_tone_with_five=True,
                                    errors=lambda s: ["?"])[0] for c in run]
        for ch, reading in zip(run, readings):
            m = re.fullmatch(r"([a-zü]+)([1-5])", reading.replace("ü", "v"))
            if m is None:
                raise TextError(f"character {_describe(ch)} has no pinyin reading known to pypinyin; "
                                "replace it with a common character or give the text as pinyin")
            normal, tone = m.group(1), int(m.group(2))
            initial, final = _split(normal)
            out.append(Syllable(ch, f"{normal}{tone}", initial, final, tone))
    return out


_TOKEN = re.compile(r"[^\s'’‘`]+")


def _pinyin_piece(piece, token, toned):
    """A Syllable from one syllable-sized piece of a pinyin token."""
    m = re.fullmatch(r"([a-z]+)([0-5]?)", piece)
    if m is None:
        raise TextError(f"{token!r} is not pinyin; write syllables in Latin letters with optional tone "
                        "digits 1-5 (zhong1 guo2)")
    normal, digit = m.group(1), m.group(2)
    valid = _valid_syllables()
    if normal not in valid:
        # ü after j, q, x, y may be written v; pypinyin's dictionary spells it u
        alt = re.sub(r"^([jqxy])v", r"\1u", normal)
        if alt in valid:
            normal = alt
        elif not digit and not toned:
            raise TextError(f"{token!r} is not a pinyin syllable; separate toneless syllables with spaces "
                            "or apostrophes (zhong guo, xi'an) or add tone digits (zhong1guo2)")
        else:
            where = repr(piece) if piece == token else f"{piece!r} in {token!r}"
            raise TextError(f"{where} is not a Mandarin syllable; check the spelling "
                            "(tone digits follow each syllable: zhong1guo2)")
    tone = None if digit == "" else (5 if digit in ("0", "5") else int(digit))
    if tone is None and toned:
        tone = 5  # an unmarked syllable in tone-marked or digit text is neutral
    initial, final = _split(normal)
    return Syllable(piece, normal + ("" if tone is None else str(tone)), initial, final, tone)


def _segment_marked(word, token):
    """Tone-marked pinyin ``zhōngguó`` -> ``zhong1guo2``.

    Pinyin orthography writes an apostrophe before a syllable that starts with
    a, o or e, so a segmentation into valid syllables where no later syllable
    starts with a vowel and each syllable holds at most one tone mark is
    accepted when it is the only one.
    """
    from pypinyin.contrib.tone_convert import to_normal, to_tone3

    plain = to_normal(word).replace("ü", "v")
    marks = [c for c in word if not c.isascii() and c not in "üv"]
    if len(plain) != len(word):
        raise TextError(f"cannot read {token!r} as pinyin; write tone digits instead (zhong1 guo2)")
    valid = _valid_syllables()
    found = []

    def walk(i, parts):
        if len(found) > 1:
            return
        if i == len(plain):
            found.append(list(parts))
            return
        for j in range(min(len(plain), i + 6), i, -1):
            piece = plain[i:j]
            if piece not in valid or (parts and piece[0] in "aoe"):
                continue
            if sum(1 for c in word[i:j] if not c.isascii() and c not in "üv") > 1:
                continue
            walk(j, [*parts, (i, j)])

    walk(0, [])
    if len(found) != 1 or not marks:
        raise TextError(f"cannot split {token!r} into pinyin syllables unambiguously; separate them with "
                        "spaces or apostrophes (zhōng guó)")
    out = []
    for i, j in found[0]:
        piece = to_tone3(word[i:j], neutral_tone_with_five=True).replace("ü", "v")
        out.append(piece if piece[-1].isdigit() else piece + "5")
    return "".join(out)


def _pinyin_mode(text):
    out = []
    buf = []

    def flush():
        word = "".join(buf)
        buf.clear()
        if not word:
            return
        token = word
        low = word.lower().replace("u:", "v").replace("ü", "v").replace("Ü", "v")
        marked = any(unicodedata.combining(c) or (unicodedata.decomposition(c) and c.isalpha()
                                                  and not c.isascii()) for c in low)
        if marked:
            low = _segment_marked(unicodedata.normalize("NFC", low), token)
        if not re.fullmatch(r"[a-z0-5]+", low):
            bad = next(c for c in low if not re.fullmatch(r"[a-z0-5]", c))
            raise TextError(f"cannot read {_describe(bad)} in {token!r}: pinyin uses Latin letters, "
                            "ü (or v) and tone digits 1-5 (zhong1 guo2)")
        if low[0].isdigit():
            raise TextError(f"{token!r} starts with a digit; tone digits follow their syllable "
                            "(zhong1 guo2); write numbers as syllables (san1)")
        has_digits = any(c.isdigit() for c in low)
        pieces = re.findall(r"[a-z]+[0-5]?", low)
        toned = marked or has_digits
        if len(pieces) > 1 and not toned:
            raise TextError(f"{token!r} is not pinyin; separate syllables with spaces")
        for piece in pieces:
            if re.fullmatch(r"[a-z]+[0-5]?", piece) is None:  # pragma: no cover - findall guarantees it
                raise TextError(f"{token!r} is not pinyin")
            out.append(_pinyin_piece(piece, token, toned))

    for ch in text:
        kind = _pause_kind(ch) if not (ch.isalnum() or unicodedata.combining(ch) or ch == ":") else False
        if ch == ":" and buf and buf[-1].lower() == "u":
            buf.append(ch)  # u: spelling of ü
            continue
        if kind is False:
            buf.append(ch)
            continue
        flush()
        if kind:
            out.append(Pause(ch, kind))
    flush()
    return out


def _tidy(units):
    """Merge runs of pauses, drop leading and trailing ones."""
    out = []
    for u in units:
        if isinstance(u, Pause):
            if not out:
                continue
            if isinstance(out[-1], Pause):
                prev = out[-1]
                kind = "long" if "long" in (prev.kind, u.kind) else "short"
                out[-1] = Pause(prev.text + u.text, kind)
                continue
        out.append(u)
    while out and isinstance(out[-1], Pause):
        out.pop()
    return tuple(out)


def syllabify(text):
    """Split Mandarin text (characters or pinyin) into syllables and pauses.

    Parameters
    ----------
    text : str
        Chinese characters, or pinyin (see the module docstring for the rules).

    Returns
    -------
    tuple of Syllable and Pause
        In reading order; never starts or ends with a pause, never has two
        pauses in a row.

    Raises
    ------
    TextError
        Empty text, no syllable, or something that cannot be read; the message
        names it and says what to do.

    Examples
    --------
    >>> [u.pinyin for u in syllabify("zhōng guó")]
    ['zhong1', 'guo2']
    >>> [u.final for u in syllabify("六对论")]
    ['iou', 'uei', 'uen']
    >>> syllabify("，。")
    Traceback (most recent call last):
    ...
    lipcal.errors.TextError: text '，。' holds no syllable (only punctuation or spaces); ...
    """
    if not isinstance(text, str):
        raise TextError(f"text must be a string, got {type(text).__name__}")
    if not text.strip():
        raise TextError("text is empty; give Chinese characters (中国科大) or pinyin (zhong1 guo2 ke1 da4)")
    text = unicodedata.normalize("NFC", text)
    has_han = any(_hanlike(c) for c in text)
    units = _char_mode(text) if has_han else _pinyin_mode(text)
    units = _tidy(units)
    if not any(isinstance(u, Syllable) for u in units):
        shown = text if len(text) <= 20 else text[:20] + "..."
        raise TextError(f"text {shown!r} holds no syllable (only punctuation or spaces); "
                        "give Chinese characters or pinyin")
    return units


def syllables_only(text):
    """The :class:`Syllable` items of :func:`syllabify`, without the pauses.

    Examples
    --------
    >>> len(syllables_only("八百标兵奔北坡，炮兵并排北边跑。"))
    14
    """
    return tuple(u for u in syllabify(text) if isinstance(u, Syllable))
