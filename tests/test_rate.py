"""Tests of lipcal.rate: utterances, syllable counts and rates on espeak-ng Mandarin.

Ground truth: each sentence is spoken by espeak-ng's Mandarin voice from its
pinyin, so its syllable count is the number of characters; utterances are
separated by silences that the test inserts, so their number and times are known.
"""

import json
import shutil
import subprocess

import numpy as np
import pytest
from scipy.io import wavfile

from lipcal import rate as R
from lipcal.errors import NoAudioError, NotEnoughDataError, ParameterError, TextError
from tests.helpers import DATA

SENTENCES = ["八百标兵奔北坡炮兵并排北边跑", "中国科学技术大学位于安徽省合肥市", "今天天气很好我们去公园散步吧",
             "老师让我们每天练习写字", "他说明天会来这里看你"]
SR = 16000

needs_espeak = pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="needs espeak-ng")


def _speak(text, wpm, tmp):
    from pypinyin import Style, lazy_pinyin

    py = lazy_pinyin(text, style=Style.TONE3, neutral_tone_with_five=True)
    path = tmp / f"s{abs(hash((text, wpm)))}.wav"
    subprocess.run(["espeak-ng", "-v", "cmn-latn-pinyin", "-s", str(wpm), "-w", str(path), " ".join(py)],
                   check=True, capture_output=True)
    sr, x = wavfile.read(path)
    x = x.astype(float) / 32768.0
    # espeak-ng pads with silence: trim it so that the true speech span is known
    loud = np.flatnonzero(np.abs(x) > 0.01)
    x = x[loud[0]:loud[-1] + 1]
    from scipy.signal import resample_poly

    return resample_poly(x, SR, sr), len(py)


@pytest.fixture(scope="session")
def speech(tmp_path_factory):
    """Per speed: the sentences spoken, each as (samples at 16 kHz, syllables)."""
    if shutil.which("espeak-ng") is None:
        pytest.skip("needs espeak-ng")
    tmp = tmp_path_factory.mktemp("espeak")
    return {wpm: [_speak(s, wpm, tmp) for s in SENTENCES] for wpm in (80, 175, 300, 450)}


def _join(parts, silences):
    """Concatenate utterances with the given silences (s) before, between and after; return signal and spans."""
    out, spans, t = [np.zeros(int(silences[0] * SR))], [], silences[0]
    for (x, n), gap in zip(parts, silences[1:]):
        spans.append((t, t + x.size / SR, n))
        out += [x, np.zeros(int(gap * SR))]
        t += x.size / SR + gap
    return np.concatenate(out), spans


# ------------------------------------------------------------- utterances
@needs_espeak
def test_pauses_split_utterances_and_short_pauses_do_not(speech):
    parts = speech[175][:3]
    x, spans = _join(parts, [0.5, 1.0, 0.4, 0.6])  # pause 1.0 s splits, 0.4 s does not
    utts = R.utterances_from_audio(x, SR)
    assert len(utts) == 2
    # times: the inserted silences are exact; the syllable-onset/end detection may miss a
    # weak initial or final fricative (~30 ms each side, below 2% of a 3 s utterance)
    assert utts[0].start == pytest.approx(spans[0][0], abs=0.05)
    assert utts[0].end == pytest.approx(spans[0][1], abs=0.05)
    assert utts[1].start == pytest.approx(spans[1][0], abs=0.05)
    assert utts[1].end == pytest.approx(spans[2][1], abs=0.05)
    # a shorter min_pause splits at the 0.4 s pause too
    assert len(R.utterances_from_audio(x, SR, min_pause=0.3)) == 3


@needs_espeak
@pytest.mark.parametrize("wpm", [80, 175])
def test_syllable_count_and_rate_at_slow_and_habitual_speed(speech, wpm):
    # slow (~110) and habitual (~240 syllables/min) speech: the counter should be within one
    # syllable of every sentence (10-16 syllables: <= 10%) and the rate of the whole within 5%,
    # the project's goal for rate error
    parts = speech[wpm]
    x, spans = _join(parts, [0.3] + [1.2] * len(parts))
    utts = R.utterances_from_audio(x, SR)
    assert len(utts) == len(parts)
    for u, (a, b, n) in zip(utts, spans):
        assert abs(u.syllables - n) <= 1
    total_true = sum(n for *_, n in spans) / sum(b - a for a, b, _ in spans)
    total = sum(u.syllables for u in utts) / sum(u.duration for u in utts)
    assert total == pytest.approx(total_true, rel=0.05)


@needs_espeak
@pytest.mark.parametrize("wpm", [300, 450])
def test_fast_speech_loses_fewer_syllables_than_the_plain_counter(speech, wpm):
    # very fast speech (~460 and ~620 syllables/min): the plain de Jong & Wempe counter merges
    # syllables; lipcal's must lose fewer in total, and no more than 20% at 620/min
    true = sum(n for _, n in speech[wpm])
    new = sum(R.syllable_nuclei(x, SR).size for x, _ in speech[wpm])
    old = sum(R.syllable_nuclei(x, SR, method="dejong").size for x, _ in speech[wpm])
    assert abs(new - true) <= abs(old - true)
    assert abs(new - true) <= 0.2 * true


def test_silence_gives_no_utterances():
    assert R.utterances_from_audio(np.zeros(SR), SR) == ()
    assert R.syllable_nuclei(1e-6 * np.ones(SR), SR).size == 0


def test_bad_audio_input():
    with pytest.raises(ParameterError, match="NaN"):
        R.utterances_from_audio(np.full(SR, np.nan), SR)
    with pytest.raises(NotEnoughDataError, match="0.2 s"):
        R.utterances_from_audio(np.zeros(100), SR)
    with pytest.raises(ParameterError, match="min_pause"):
        R.utterances_from_audio(np.zeros(SR), SR, min_pause=-1)
    with pytest.raises(ParameterError, match="method"):
        R.syllable_nuclei(np.zeros(SR), SR, method="praat")


# ------------------------------------------------------------------ text
def test_text_syllables_characters_and_pinyin():
    assert [u.syllables for u in R.text_syllables("八百标兵奔北坡，炮兵并排北边跑。中国科大！")] == [7, 7, 4]
    assert R.text_syllables("bā bǎi biāo bīng")[0].syllables == 4
    assert R.text_syllables("ba1bai3biao1bing1")[0].syllables == 4
    assert R.text_syllables("xi'an")[0].syllables == 2
    assert R.text_syllables("zhongguo kexue")[0].syllables == 4
    assert R.text_syllables("lü4 nü3")[0].syllables == 2
    assert R.text_syllables("我们 women")[0].syllables == 4


def test_text_errors():
    with pytest.raises(TextError, match="number"):
        R.text_syllables("2009年")
    with pytest.raises(TextError, match="not pinyin"):
        R.text_syllables("hello world")
    with pytest.raises(TextError, match="no syllables"):
        R.text_syllables("，。！")


def test_alignment_merges_sentences_spoken_without_a_pause():
    text = R.text_syllables("八百标兵奔北坡，炮兵并排北边跑。中国科大。今天天气很好。")
    audio = [R.Utterance(0.0, 3.0, 13, 260.0, "audio"), R.Utterance(4.0, 5.0, 4, 240.0, "audio"),
             R.Utterance(6.0, 7.5, 6, 240.0, "audio")]
    out = R.align_utterances(text, audio)
    assert [u.syllables for u in out] == [14, 4, 6]
    assert out[0].rate == pytest.approx(60 * 14 / 3.0)
    assert out[0].source == "transcript"
    # one sentence split by a long pause spans two audio utterances
    out = R.align_utterances(R.text_syllables("八百标兵奔北坡炮兵并排北边跑"), audio[:1] + [
        R.Utterance(4.0, 6.0, 7, 210.0, "audio")])
    assert [(u.start, u.end, u.syllables) for u in out] == [(0.0, 6.0, 14)]


# ----------------------------------------------------------- from files
@pytest.fixture(scope="session")
def files(tmp_path_factory, speech):
    """A WAV of three utterances, a silent video, and the same video with the WAV as its audio."""
    from lipcal.tracking.video import write_video

    tmp = tmp_path_factory.mktemp("rate_files")
    x, spans = _join(speech[175][:3], [0.5, 1.0, 1.0, 0.5])
    wav = tmp / "speech.wav"
    wavfile.write(wav, SR, (x * 32767).astype(np.int16))
    duration = x.size / SR
    silent = tmp / "silent.mp4"
    n = int(duration * 10)
    write_video(silent, (np.full((48, 64, 3), 100, np.uint8) for _ in range(n)), fps=10.0)
    video = tmp / "talk.mp4"
    subprocess.run(["ffmpeg", "-v", "error", "-y", "-i", str(silent), "-i", str(wav), "-c:v", "copy",
                    "-c:a", "aac", "-shortest", str(video)], check=True)
    return {"wav": wav, "silent": silent, "video": video, "spans": spans, "duration": n / 10.0}


@needs_espeak
def test_measure_rate_from_audio_and_video(files):
    for key in ("wav", "video"):
        rep = R.measure_rate(files[key])
        assert rep.timing == "audio"
        assert len(rep.utterances) == 3
        for u, (a, b, n) in zip(rep.utterances, files["spans"]):
            assert u.start == pytest.approx(a, abs=0.06)  # AAC adds ~20 ms of priming; see above for 50 ms
            assert abs(u.syllables - n) <= 1


@needs_espeak
def test_measure_rate_with_a_transcript_reports_both(files):
    text = "，".join(SENTENCES[:3])
    rep = R.measure_rate(files["wav"], text=text)
    assert [u.syllables for u in rep.utterances] == [len(s) for s in SENTENCES[:3]]
    assert [u.source for u in rep.utterances] == ["transcript"] * 3
    assert len(rep.audio_utterances) == 3 and len(rep.text_utterances) == 3
    for u, (a, b, n) in zip(rep.utterances, files["spans"]):
        assert u.rate == pytest.approx(60 * n / (b - a), rel=0.05)  # the 5% goal


@needs_espeak
def test_a_transcript_that_does_not_match_is_refused(files):
    with pytest.raises(TextError, match="does not seem to be the transcript"):
        R.measure_rate(files["wav"], text=SENTENCES[0])


@needs_espeak
def test_no_audio_needs_text_or_rates(files):
    with pytest.raises(NoAudioError, match="--text.*--rates"):
        R.measure_rate(files["silent"])
    d = files["duration"]
    rep = R.measure_rate(files["silent"], rates=[200, 250])
    assert rep.timing == "duration split"
    assert [(u.start, u.end, u.rate, u.source) for u in rep.utterances] == [
        (0.0, pytest.approx(d / 2), 200.0, "given"), (pytest.approx(d / 2), pytest.approx(d), 250.0, "given")]
    rep = R.measure_rate(files["silent"], rates=[200, 250], boundaries=[0.5, 2.0, 3.0])
    assert rep.timing == "boundaries" and rep.utterances[1].start == 2.0
    rep = R.measure_rate(files["silent"], text="八百标兵，奔北坡")
    assert [u.syllables for u in rep.utterances] == [4, 3]
    assert rep.utterances[0].end == pytest.approx(d * 4 / 7)
    with pytest.raises(ParameterError, match="3 increasing"):
        R.measure_rate(files["silent"], rates=[200, 250], boundaries=[0.0, 1.0])
    with pytest.raises(ParameterError, match="positive"):
        R.measure_rate(files["silent"], rates=[200, -1])


@needs_espeak
def test_given_rates_take_the_audio_utterance_times(files):
    rep = R.measure_rate(files["wav"], rates=[100, 200, 300])
    assert rep.timing == "audio"
    assert [u.rate for u in rep.utterances] == [100.0, 200.0, 300.0]
    assert rep.utterances[1].start == pytest.approx(files["spans"][1][0], abs=0.05)


@needs_espeak
def test_cli_rate_json(files, capsys):
    from lipcal.cli import main

    assert main(["rate", str(files["wav"]), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["utterances"]) == 3
    assert set(out["utterances"][0]) >= {"start", "end", "syllables", "rate"}
    assert main(["rate", str(files["silent"])]) == 2
    assert "--rates" in capsys.readouterr().err
    assert main(["rate", str(files["silent"]), "--rates", "200,250", "--json"]) == 0
    assert [u["rate"] for u in json.loads(capsys.readouterr().out)["utterances"]] == [200.0, 250.0]
    assert main(["rate", str(files["wav"]), "--text", "，".join(SENTENCES[:3])]) == 0
    assert "transcript" in capsys.readouterr().out


@pytest.mark.parametrize("label", ["slow", "habitual", "fast"])
def test_sample_videos(sample_videos, label):
    # the synthesizer's sample videos (espeak-ng speech track, utterances 1 s apart): every
    # utterance found with its syllables, rate within the project's 5% of truth. The audio
    # onset of a syllable starting with b is its burst, the truth's the closure before it
    # (silent): that makes the audio rate ~1% high, well inside 5%.
    folder = sample_videos / label
    if not (folder / "video.mp4").exists():
        pytest.skip("sample videos not built")
    truth = json.loads((folder / "truth.json").read_text())
    for text in (None, truth["text"]):
        rep = R.measure_rate(folder / "video.mp4", text=text)
        assert len(rep.utterances) == len(truth["utterances"])
        for u, tu in zip(rep.utterances, truth["utterances"]):
            assert u.syllables == tu["syllables"]
            assert u.rate == pytest.approx(tu["rate"], rel=0.05)


# ------------------------------------------------------- a given count
@needs_espeak
def test_a_given_count_times_one_utterance_over_the_audio(files):
    # three sentences with 1 s pauses, given as one utterance: timed from the first onset to the
    # last end (pauses included), the rate within the project's 5% of the truth
    spans = files["spans"]
    n = sum(k for *_, k in spans)
    rep = R.measure_rate(files["wav"], syllables=n)
    (u,) = rep.utterances
    assert (u.source, u.syllables, rep.timing) == ("given", n, "audio")
    assert u.rate == pytest.approx(60 * n / (spans[-1][1] - spans[0][0]), rel=0.05)
    assert u.confident and len(rep.audio_utterances) == 3
    # a count far from the audio's is kept, with the doubt stated
    rep = R.measure_rate(files["wav"], syllables=3 * n)
    assert rep.utterances[0].syllables == 3 * n
    assert "the audio counts about" in rep.utterances[0].low_confidence
    # given boundaries; no audio: the file's duration
    rep = R.measure_rate(files["wav"], syllables=n, boundaries=[0.5, 2.5])
    assert rep.timing == "boundaries" and rep.utterances[0].rate == pytest.approx(30.0 * n)
    rep = R.measure_rate(files["silent"], syllables=n)
    assert rep.timing == "duration split" and rep.utterances[0].end == pytest.approx(files["duration"])


@needs_espeak
def test_a_given_count_is_checked(files):
    with pytest.raises(ParameterError, match="whole number"):
        R.measure_rate(files["wav"], syllables=0)
    with pytest.raises(ParameterError, match="whole number"):
        R.measure_rate(files["wav"], syllables=2.5)
    with pytest.raises(ParameterError, match="not text and syllables"):
        R.measure_rate(files["wav"], syllables=5, text="八百标兵")
    with pytest.raises(ParameterError, match="2 increasing"):
        R.measure_rate(files["wav"], syllables=5, boundaries=[0.0, 1.0, 2.0])


def test_a_given_count_on_real_english():
    # English: no transcript counter, but the count given; GRID's "lay red with p nine again"
    rep = R.measure_rate(DATA / "speech" / "grid_lrwp9a.flac", syllables=7)
    (u,) = rep.utterances
    assert u.syllables == 7 and u.source == "given"
    # timed by the audio: its edges lie within 0.25 s of the forced-aligned speech (0.61-2.26 s)
    assert u.start == pytest.approx(0.61, abs=0.25) and u.end == pytest.approx(2.26, abs=0.25)


# -------------------------------------------------------- bad input
@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    """WAV files of bad input: silence, a tone, clipping, one syllable, 8 kHz, a silent channel."""
    from scipy.signal import resample_poly

    from lipcal.tracking.video import read_audio

    tmp = tmp_path_factory.mktemp("bad_audio")
    g, sr = read_audio(DATA / "speech" / "grid_bbaf2n.flac")
    five, _ = read_audio(DATA / "speech" / "cards_004_five.flac")
    t = np.arange(3 * SR) / SR
    c = 0.05 * np.abs(g).max()
    out = {}
    for name, x, rate in (("silence", np.zeros(3 * SR), SR), ("tone", 0.3 * np.sin(2 * np.pi * 440 * t), SR),
                          ("clipped", np.clip(g, -c, c) / c * 0.99, SR), ("one_syllable", five, SR),
                          ("8k", resample_poly(g, 1, 2), 8000), ("stereo", np.stack([g, 0 * g], axis=1), SR),
                          ("mono", g, SR)):
        out[name] = tmp / f"{name}.wav"
        wavfile.write(out[name], rate, (np.clip(x, -1, 1) * 32767).astype(np.int16))
    return out


def test_bad_input_gives_a_message_or_a_stated_low_confidence(bad):
    with pytest.raises(NotEnoughDataError, match="no speech found"):
        R.measure_rate(bad["silence"])
    with pytest.raises(NotEnoughDataError, match="steady sound"):
        R.measure_rate(bad["tone"])
    (u,) = R.measure_rate(bad["clipped"]).utterances
    assert "clipped" in u.low_confidence and not u.confident
    (u,) = R.measure_rate(bad["one_syllable"]).utterances
    assert u.syllables == 1 and "only 1 syllable" in u.low_confidence
    # 8 kHz and a silent channel: counted as well as the 16 kHz mono file, and said so
    mono = R.measure_rate(bad["mono"])
    for key, note in (("8k", "band-limited"), ("stereo", "1 of 2 channels silent")):
        rep = R.measure_rate(bad[key])
        assert [u.syllables for u in rep.utterances] == [u.syllables for u in mono.utterances], key
        assert all(u.confident for u in rep.utterances)
        assert note in rep.audio_check.notes()[0]


def test_cli_states_low_confidence(bad, capsys):
    from lipcal.cli import main

    assert main(["rate", str(bad["one_syllable"])]) == 0
    out = capsys.readouterr().out
    assert "low confidence, utterance 0: only 1 syllable" in out
    assert main(["rate", str(bad["stereo"]), "--syllables", "6", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["utterances"][0]["source"] == "given" and rep["utterances"][0]["syllables"] == 6
    assert rep["audio_check"]["silent_channels"] == 1
    assert main(["rate", str(bad["tone"])]) == 2
    err = capsys.readouterr().err
    assert "steady sound" in err and len(err.strip().splitlines()) == 1
    assert main(["rate", str(bad["clipped"]), "--counter", "adaptive", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["method"] == "adaptive" and "clipped" in rep["utterances"][0]["low_confidence"]
