"""The study page's strings: every visible string in the table, in English and Chinese."""

import re
from importlib import resources

import pytest

from lipcal.errors import ParameterError
from lipcal.evaluate.items import DAM_FEATURES
from lipcal.evaluate.strings import LANGUAGES, STRINGS, check_lang, render_page

ASSETS = resources.files("lipcal.evaluate") / "assets"
PAGE = (ASSETS / "index.html").read_text(encoding="utf-8")
SCRIPT = (ASSETS / "study.js").read_text(encoding="utf-8")
CJK = re.compile(r"[\u3000-\u303f\u4e00-\u9fff\uff00-\uffef]")
# the same in both languages: the page's language code aside, the letters of the two choices
NOT_TRANSLATED = {"caption.a", "caption.b"}


def script_keys():
    keys = set(re.findall(r'\bT\("([a-z_.]+)"', SCRIPT))
    keys |= {k for pair in re.findall(r'\? "([a-z_.]+)" : "([a-z_.]+)"', SCRIPT) for k in pair}
    keys |= {f"feature.{code}" for code in DAM_FEATURES} if 'T("feature." + code)' in SCRIPT else set()
    return keys - {"feature."}


def test_every_language_has_every_string():
    assert set(STRINGS) == set(LANGUAGES) == {"en", "zh"}
    assert set(STRINGS["zh"]) == set(STRINGS["en"])
    used = set(re.findall(r"\{\{([a-z_.]+)\}\}", PAGE)) | script_keys()
    assert used <= set(STRINGS["en"]), used - set(STRINGS["en"])
    # and the table holds nothing the page does not use (the builder's strings aside)
    builder = {"note.synthetic", "note.partial", "study.title"}
    assert set(STRINGS["en"]) - used - builder == set()


def test_the_page_has_no_text_outside_the_table():
    # between tags, only placeholders (and the rating bands' numbers) remain
    text = re.sub(r"<script.*?</script>|<style.*?</style>|<[^>]+>", "\n", PAGE, flags=re.S)
    words = re.sub(r"\{\{[a-z_.]+\}\}|\d+-\d+|:", " ", text).split()
    assert words == [], words
    # the script's visible text goes through T(): no English sentence is written into the page directly
    assert not re.findall(r'textContent = "[A-Za-z]', SCRIPT)


@pytest.mark.parametrize("lang", sorted(STRINGS))
def test_a_rendered_page_is_complete(lang):
    page = render_page(PAGE, lang)
    assert "{{" not in page and f'<html lang="{STRINGS[lang]["html.lang"]}">' in page
    assert STRINGS[lang]["button.start"] in page


def test_chinese_strings_are_chinese_and_placeholders_kept():
    for key, en in STRINGS["en"].items():
        zh = STRINGS["zh"][key]
        assert set(re.findall(r"\{\w+\}", zh)) == set(re.findall(r"\{\w+\}", en)), key
        if key not in NOT_TRANSLATED | {"html.lang"}:
            assert CJK.search(zh), (key, zh)


def test_english_feature_labels_are_the_dam_features():
    assert {code: STRINGS["en"][f"feature.{code}"] for code in DAM_FEATURES} == DAM_FEATURES


def test_unknown_language_is_one_clear_error():
    assert check_lang(" ZH ") == "zh"
    for bad in ("fr", "", None, "zh-TW"):
        with pytest.raises(ParameterError, match="unknown interface language .*en \\(English\\), zh"):
            check_lang(bad)
