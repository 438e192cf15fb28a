"""The Mandarin front end: characters or pinyin -> syllables (initial, final, tone) and pauses."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lipcal.errors import LipcalError, TextError
from lipcal.synth.text import Pause, Syllable, syllabify, syllables_only


def _split(text):
    return [(u.initial, u.final) for u in syllables_only(text)]


def test_characters_give_initials_finals_and_tones():
    units = syllables_only("中国科大")
    assert [u.pinyin for u in units] == ["zhong1", "guo2", "ke1", "da4"]
    assert [u.tone for u in units] == [1, 2, 1, 4]
    assert [u.text for u in units] == list("中国科大")


def test_zero_initials_y_w_and_u_umlaut():
    # y and w spell medials, not initials; ü is v (also after j q x y where it is written u)
    assert _split("雨我安月") == [("", "v"), ("", "uo"), ("", "an"), ("", "ve")]
    assert _split("女绿居去") == [("n", "v"), ("l", "v"), ("j", "v"), ("q", "v")]
    assert _split("六对论") == [("l", "iou"), ("d", "uei"), ("l", "uen")]


def test_neutral_tone_and_phrase_polyphones():
    assert [u.pinyin for u in syllables_only("的")] == ["de5"]
    assert syllables_only("重庆")[0].pinyin == "chong2"    # read in its word, not as zhong4


def test_pinyin_input_forms():
    assert [u.pinyin for u in syllables_only("zhong1 guo2")] == ["zhong1", "guo2"]
    assert [u.pinyin for u in syllables_only("zhong1guo2")] == ["zhong1", "guo2"]
    assert [u.pinyin for u in syllables_only("Zhōngguó")] == ["zhong1", "guo2"]
    assert [u.pinyin for u in syllables_only("zhong guo")] == ["zhong", "guo"]
    assert [u.tone for u in syllables_only("zhong guo")] == [None, None]
    assert [u.pinyin for u in syllables_only("xi'an")] == ["xi", "an"]
    assert [u.pinyin for u in syllables_only("xian")] == ["xian"]
    assert _split("lü4 nu:3 nv3 ju4") == [("l", "v"), ("n", "v"), ("n", "v"), ("j", "v")]
    assert [u.tone for u in syllables_only("ma0 ma5")] == [5, 5]


def test_syllabic_nasals():
    assert _split("n2 m2 hm") == [("", "n"), ("", "m"), ("h", "m")]


def test_pauses_short_long_merged_and_trimmed():
    units = syllabify("。八百，标兵！奔、。北坡。")
    kinds = [u.kind if isinstance(u, Pause) else "syl" for u in units]
    assert kinds == ["syl", "syl", "short", "syl", "syl", "long", "syl", "long", "syl", "syl"]
    assert isinstance(units[0], Syllable) and isinstance(units[-1], Syllable)
    # brackets, quotes, spaces and apostrophes are not pauses
    assert all(isinstance(u, Syllable) for u in syllabify("“中国” （科大） 中 国"))


@pytest.mark.parametrize("text, named", [
    ("", "empty"),
    ("   ", "empty"),
    ("，。！", "no syllable"),
    ("中国abc科大", "'abc'"),
    ("中3国", "'3'"),
    ("中国😀", "GRINNING FACE"),
    ("zhongguo", "'zhongguo'"),
    ("zhong1 gxo2", "'gxo2'"),
    ("hello world", "'hello'"),
    ("1ma", "'1ma'"),
    ("あいう", "HIRAGANA"),
    ("中㐂国", "CJK UNIFIED IDEOGRAPH-3402"),
])
def test_bad_text_names_the_offender(text, named):
    with pytest.raises(TextError) as err:
        syllabify(text)
    msg = str(err.value)
    assert named in msg
    assert "\n" not in msg


def test_non_string_is_a_text_error():
    with pytest.raises(TextError):
        syllabify(None)


_ALPHABET = st.sampled_from(list("中国科大八百标兵奔北坡女绿雨安的") + list("，。！、,.?;:'’ “”()")
                            + list("abcdefghijklmnopqrstuvwxyzüāóǚ") + list("0123456789") + ["😀", "ㄅ", "\t", "㐂"])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(_ALPHABET, max_size=24))
def test_random_mixtures_raise_only_text_errors(text):
    try:
        units = syllabify(text)
    except TextError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert units and isinstance(units[0], Syllable) and isinstance(units[-1], Syllable)
    for a, b in zip(units, units[1:]):
        assert not (isinstance(a, Pause) and isinstance(b, Pause))


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=16))
def test_arbitrary_unicode_raises_only_text_errors(text):
    try:
        syllabify(text)
    except LipcalError as exc:
        assert isinstance(exc, TextError)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.sampled_from(["zhong1", "guo2", "ke1", "da4", "ba1", "nv3", "yue4", "er2", "a1"]),
                min_size=1, max_size=8))
def test_spaced_pinyin_round_trips(pieces):
    assert [u.pinyin for u in syllables_only(" ".join(pieces))] == pieces
    assert [u.pinyin for u in syllables_only("".join(pieces))] == pieces  # tone digits split them
