"""The study page's visible text, in each interface language.

Every string a viewer sees on the study page comes from :data:`STRINGS`:
``index.html`` names them as ``{{key}}`` (filled in when the page is written,
:func:`render_page`), ``study.js`` as ``T("key", {...})`` with ``{name}``
placeholders (the manifest carries the table of the study's language). The
languages are English (``en``) and Simplified Chinese (``zh``), chosen with
``lipcal eval make --lang``. The CSV the page downloads is the same in every
language (codes, not labels).

Examples
--------
>>> check_lang("zh"), STRINGS["zh"]["button.start"]
('zh', '开始')
>>> "{{button.start}}" in render_page("<b>{{button.start}}</b>", "en")
False
"""

from __future__ import annotations

import html
import re

from ..errors import ParameterError

__all__ = ["LANGUAGES", "STRINGS", "check_lang", "strings", "render_page"]

LANGUAGES = {"en": "English", "zh": "简体中文 (Simplified Chinese)"}
"""Interface languages: code to name."""

_EN = {
    # the page around the tests (index.html)
    "html.lang": "en",
    "page.title": "lipcal lip-animation study",
    "page.noscript": "This study needs JavaScript. Open index.html in a current browser.",
    "intro.lead": "You will watch short silent clips of lips speaking Mandarin syllables.",
    "intro.vcmrt_name": "Matching test (VCMRT)",
    "intro.vcmrt_text": ("watch the reference clip, then two animations (A and B). Pick the one that says the "
                         "same syllables as the reference and rate how well it matches."),
    "intro.dam_name": "Acceptability test (DAM)",
    "intro.dam_text": "watch the reference clip, then one animation, and rate six features of the animation.",
    "intro.flow": ("Clips play in turn; when all have played, you can answer (use \u201cPlay again\u201d as often "
                   "as you like). At the end, download your answers and send the file to the researcher."),
    "intro.viewer": "Your viewer ID (initials or a code the researcher gave you):",
    "button.start": "Start",
    "button.replay": "Play again",
    "button.next": "Next",
    "button.download": "Download answers (CSV)",
    "caption.reference": "Reference",
    "caption.a": "A",
    "caption.b": "B",
    "caption.animation": "Animation",
    "vcmrt.heading": "Matching test",
    "vcmrt.question": "Which animation says the same as the reference?",
    "vcmrt.rating": "How well does it match? (0-100)",
    "band.very_good": "very good",
    "band.good": "good",
    "band.fair": "fair",
    "band.low": "below 60",
    "band.hard": "hard to understand",
    "dam.heading": "Acceptability test",
    "dam.legend": "Rate the animation, 0-100 each",
    "dam.scale": "0 = not at all like the reference, 100 = just like it.",
    "done.heading": "Thank you",
    "done.text": "Download your answers and send the file to the researcher.",
    "error.no_data": "study-data.js is missing or not a lipcal study; rebuild the study with 'lipcal eval make'.",
    # said by study.js while the study runs
    "intro.carrier": ("In the matching test every clip says its syllables inside the phrase \u201c{carrier}\u201d: "
                      "watch the syllables in the gap."),
    "intro.counts": "{n_vcmrt} matching items and {n_dam} acceptability items.",
    "intro.practice": "Each test begins with {n} practice trial(s): they are marked and not scored.",
    "intro.seed": "Order seed for this viewer: {seed}",
    "resumed": "Welcome back: your {n} answered item(s) were kept; continuing.",
    "progress": "({k} of {n})",
    "progress.practice": "(practice {k} of {n})",
    "practice.note": "Practice trial: your answer is not scored.",
    "practice.over": "The practice is over: from now on your answers count.",
    "caption.reference_real": "Reference (real video)",
    "caption.reference_synthetic": "Reference (synthesizer, reference profile)",
    "status.playing": "Playing {clip}...",
    "status.played": "All clips played.",
    "error.play": "A clip could not be played ({src}): {message}",
    "error.load": "Clip {src} could not be loaded; is the study folder complete?",
    "done.line": "{n} answers; viewer {viewer}, order seed {seed} (rows are in the order shown); file {file}",
    # written into the manifest by the study builder
    "study.title": "Lip-animation study (lipcal)",
    "note.synthetic": ("No real video was given: every reference clip is the synthesizer's rendering from the "
                       "reference (default) profile, not a recording of a speaker."),
    "note.partial": ("Reference clips marked 'synthesizer' are renderings from the reference (default) profile: "
                     "no real video was given for them."),
    "feature.speed": "realism of lip speed",
    "feature.transition": "mouth-shape transitions",
    "feature.shape": "mouth-shape realism",
    "feature.amplitude": "lip movement amplitude",
    "feature.corners": "mouth-corner naturalness",
    "feature.overall": "overall",
}

_ZH = {
    "html.lang": "zh-Hans",
    "page.title": "lipcal 唇形动画实验",
    "page.noscript": "本实验需要 JavaScript。请用较新的浏览器打开 index.html。",
    "intro.lead": "您将观看一些无声的短视频，视频中的嘴唇在说普通话音节。",
    "intro.vcmrt_name": "匹配测试（VCMRT）",
    "intro.vcmrt_text": ("先看参考视频，再看两段动画（A 和 B）。"
                         "选出与参考视频说相同音节的那一段，并评价它匹配得有多好。"),
    "intro.dam_name": "可接受度测试（DAM）",
    "intro.dam_text": "先看参考视频，再看一段动画，然后为这段动画的六个方面打分。",
    "intro.flow": ("视频依次播放；全部播放完后即可作答（可以随时使用“再播放一次”）。"
                   "结束时请下载您的答案，并把文件发给研究者。"),
    "intro.viewer": "您的观看者编号（姓名缩写或研究者给您的代码）：",
    "button.start": "开始",
    "button.replay": "再播放一次",
    "button.next": "下一题",
    "button.download": "下载答案（CSV）",
    "caption.reference": "参考",
    "caption.a": "A",
    "caption.b": "B",
    "caption.animation": "动画",
    "vcmrt.heading": "匹配测试",
    "vcmrt.question": "哪一段动画与参考视频说的相同？",
    "vcmrt.rating": "匹配得有多好？（0-100）",
    "band.very_good": "很好",
    "band.good": "好",
    "band.fair": "一般",
    "band.low": "60 以下",
    "band.hard": "难以理解",
    "dam.heading": "可接受度测试",
    "dam.legend": "请为这段动画打分，每项 0-100",
    "dam.scale": "0 = 完全不像参考视频，100 = 与参考视频一模一样。",
    "done.heading": "谢谢！",
    "done.text": "请下载您的答案，并把文件发给研究者。",
    "error.no_data": "缺少 study-data.js，或它不是 lipcal 实验的数据；请用“lipcal eval make”重新生成实验。",
    "intro.carrier": "匹配测试中，每段视频都把音节放在短语“{carrier}”中说出：请注意空缺处的音节。",
    "intro.counts": "共 {n_vcmrt} 道匹配题和 {n_dam} 道可接受度题。",
    "intro.practice": "每项测试开头有 {n} 道练习题：练习题有标注，不计分。",
    "intro.seed": "该观看者的顺序种子：{seed}",
    "resumed": "欢迎回来：您已作答的 {n} 道题已保存，现在继续。",
    "progress": "（第 {k} 题，共 {n} 题）",
    "progress.practice": "（练习第 {k} 题，共 {n} 题）",
    "practice.note": "练习题：您的回答不计分。",
    "practice.over": "练习结束：从现在起您的回答将计分。",
    "caption.reference_real": "参考（真实视频）",
    "caption.reference_synthetic": "参考（合成器，参考说话人模型）",
    "status.playing": "正在播放：{clip}……",
    "status.played": "所有视频都已播放完毕。",
    "error.play": "有一段视频无法播放（{src}）：{message}",
    "error.load": "视频 {src} 无法加载；实验文件夹是否完整？",
    "done.line": "共 {n} 条答案；观看者 {viewer}，顺序种子 {seed}（各行按显示顺序排列）；文件 {file}",
    "study.title": "唇形动画实验（lipcal）",
    "note.synthetic": "没有提供真实视频：所有参考视频都是合成器根据参考（默认）说话人模型生成的，并非说话人的录像。",
    "note.partial": "标为“合成器”的参考视频是根据参考（默认）说话人模型生成的：这些参考没有提供真实视频。",
    "feature.speed": "唇部速度的真实感",
    "feature.transition": "口型之间的过渡",
    "feature.shape": "口型的真实感",
    "feature.amplitude": "唇部运动的幅度",
    "feature.corners": "嘴角的自然程度",
    "feature.overall": "总体印象",
}

STRINGS = {"en": _EN, "zh": _ZH}
"""Language code to ``{key: text}``; every language has the same keys."""

_PLACEHOLDER = re.compile(r"\{\{([a-z_.]+)\}\}")


def check_lang(lang):
    """Validate an interface language code (:data:`LANGUAGES`).

    Raises
    ------
    ParameterError
        An unknown code, with the known ones.
    """
    if not isinstance(lang, str) or lang.strip().lower() not in STRINGS:
        known = ", ".join(f"{code} ({name})" for code, name in LANGUAGES.items())
        raise ParameterError(f"unknown interface language {lang!r}; use one of {known}")
    return lang.strip().lower()


def strings(lang):
    """The table of one language (a copy)."""
    return dict(STRINGS[check_lang(lang)])


def render_page(template, lang):
    """``template`` with each ``{{key}}`` replaced by that string of ``lang``, HTML-escaped.

    Raises
    ------
    KeyError
        A placeholder without a string (a bug of the page, caught by the tests).
    """
    table = STRINGS[check_lang(lang)]
    return _PLACEHOLDER.sub(lambda m: html.escape(table[m.group(1)], quote=True), template)
