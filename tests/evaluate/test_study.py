"""The study folder and a real browser: headless Chromium takes the study, downloads the CSV, we score it."""

import contextlib
import json
import re
import time
from pathlib import Path

import numpy as np
import pytest

from lipcal.errors import ParameterError, VideoError
from lipcal.evaluate.distance import item_weight
from lipcal.evaluate.items import DAM_FEATURES, VcmrtItem, dam_items
from lipcal.evaluate.score import read_responses, score_responses
from lipcal.evaluate.strings import STRINGS
from lipcal.evaluate.study import SYNTHETIC_NOTE, find_real, make_study, plan_study

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


def write_clip(path, k, *, seconds=0.4, size=(320, 240), fps=30):
    """A short H.264 clip of a drawn mouth (an ellipse whose opening follows a sine): test stimuli."""
    import av
    import cv2

    n = int(seconds * fps)
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=fps)
        s.width, s.height, s.pix_fmt = size[0], size[1], "yuv420p"
        for i in range(n):
            img = np.full((size[1], size[0], 3), 40, np.uint8)
            opening = int(4 + 30 * abs(np.sin(np.pi * (1 + k % 3) * i / n)))
            cv2.ellipse(img, (size[0] // 2, size[1] // 2), (60 + 5 * (k % 4), opening), 0, 0, 360,
                        (180, 60, 60), -1)
            for packet in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(packet)
        for packet in s.encode():
            out.mux(packet)


def read_manifest(folder):
    text = (Path(folder) / "study-data.js").read_text(encoding="ascii")
    prefix = "window.LIPCAL_STUDY = "
    assert text.startswith(prefix)
    return json.loads(text[len(prefix):].rstrip().rstrip(";"))


@pytest.fixture(scope="session")
def small_study(tmp_path_factory):
    """A rendered study: 3 VCMRT items (2 pairs, 1 double) at one rate and 1 DAM item, reference synthetic,
    with one practice trial opening each test."""
    folder = tmp_path_factory.mktemp("study") / "study"
    result = make_study(folder, pairs=[("ban", "dan"), ("zai", "zhai")], n_double=1, n_triple=0,
                        rates={"habitual": 190.0}, seed=5)
    assert result.n_vcmrt == 3 and result.n_dam == 1 and result.reference_kind == "synthetic"
    assert result.n_practice == 2 and result.lang == "en"
    # the default profile against itself: said plainly
    assert len(result.warnings) == 1 and "identical" in result.warnings[0]
    return folder


@pytest.fixture(scope="session")
def chinese_study(tmp_path_factory):
    """The smallest study with the Chinese interface: 1 VCMRT item, 1 DAM item, 1 practice trial of each."""
    folder = tmp_path_factory.mktemp("study-zh") / "study"
    result = make_study(folder, pairs=[("ban", "dan")], n_double=0, n_triple=0, rates={"habitual": 190.0},
                        dam_text="八百", seed=3, lang="zh")
    assert result.lang == "zh" and result.n_practice == 2
    return folder


def test_plan_shares_clips_and_says_the_reference_is_synthetic(small_study):
    m = read_manifest(small_study)
    assert m["format"] == "lipcal-study" and m["seed"] == 5
    assert m["reference_note"] == SYNTHETIC_NOTE
    assert m["carrier"] == "ba X ba"
    assert len(m["vcmrt"]) == 3 and len(m["dam"]) == 1
    assert list(m["features"]) == list(DAM_FEATURES)
    files = set()
    for it in m["vcmrt"]:
        assert it["reference_kind"] == "synthetic"
        assert it["weight"] == item_weight(it["target"], it["foil"])
        files |= {it["reference"], it["clips"]["target"], it["clips"]["foil"]}
    for it in m["dam"]:
        files |= {it["reference"], it["synthetic"]}
    # the practice items: marked apart, rendered like the others, their reference always the synthesizer's
    assert [it["id"] for it in m["practice"]["vcmrt"]] == ["p1-habitual-ma-na"]
    assert [it["id"] for it in m["practice"]["dam"]] == ["pd1-habitual"]
    for it in m["practice"]["vcmrt"]:
        assert it["reference_kind"] == "synthetic" and it["weight"] > 0
        files |= {it["reference"], it["clips"]["target"], it["clips"]["foil"]}
    for it in m["practice"]["dam"]:
        files |= {it["reference"], it["synthetic"]}
    assert m["lang"] == "en" and m["strings"] == STRINGS["en"]
    # each clip once on disk, every referenced clip present, nothing from the network
    on_disk = {str(p.relative_to(small_study)) for p in (small_study / "stimuli").iterdir()}
    assert files == on_disk
    for name in ("index.html", "study.js", "study.css"):
        text = (small_study / name).read_text(encoding="utf-8")
        assert "http://" not in text and "https://" not in text and "//cdn" not in text
    # the clips are H.264 yuv420p at the stimulus size, and say the item in the carrier
    import av

    for f in sorted(files):
        with av.open(str(small_study / f)) as c:
            v = c.streams.video[0]
            assert (v.codec_context.name, v.format.name, v.width, v.height) == ("h264", "yuv420p", 320, 240)
    ref = m["vcmrt"][0]["reference"]
    assert ref.startswith("stimuli/reference-habitual-ba_") and ref.endswith("_ba-190.mp4")


def test_make_study_with_a_real_video(tmp_path):
    real = tmp_path / "real.mp4"
    write_clip(real, 0, seconds=0.5, size=(640, 480))
    out = tmp_path / "study"
    r = make_study(out, real=real, real_text="八百", real_rate="habitual", pairs=[("ban", "dan")], n_double=0,
                   n_triple=0, rates={"habitual": 190.0})
    assert r.reference_kind == "mixed"
    m = read_manifest(out)
    assert m["dam"][0]["reference_kind"] == "real" and m["dam"][0]["text"] == "八百"
    import av

    with av.open(str(out / m["dam"][0]["reference"])) as c:
        v = c.streams.video[0]
        assert (v.width, v.height, v.format.name) == (320, 240, "yuv420p")   # scaled to fit, H.264
    # an existing study is replaced only on request
    with pytest.raises(ParameterError, match="exists"):
        make_study(out, pairs=[("ban", "dan")], n_double=0, n_triple=0, rates={"habitual": 190.0})


def test_make_study_errors_leave_nothing(tmp_path):
    out = tmp_path / "study"
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"not a video at all")
    with pytest.raises(VideoError):
        make_study(out, real=broken, real_text="ba", pairs=[("ban", "dan")], n_double=0, n_triple=0,
                   rates={"habitual": 190.0})
    assert list(tmp_path.iterdir()) == [broken]          # no study, no temporary folder
    with pytest.raises(ParameterError, match="valid range"):
        make_study(out, rates={"habitual": 400.0})
    with pytest.raises(ParameterError, match="even"):
        make_study(out, size=(321, 240))


def test_real_folder_layout(tmp_path):
    (tmp_path / "habitual" / "vcmrt").mkdir(parents=True)
    write_clip(tmp_path / "habitual" / "video.mp4", 0)
    (tmp_path / "habitual" / "truth.json").write_text(json.dumps({"text": "八百标兵", "rate": 185.0}))
    write_clip(tmp_path / "habitual" / "vcmrt" / "ban.mp4", 1)
    dam, vc = find_real(tmp_path, rates={"habitual": 190.0, "fast": 286.0})
    assert dam["habitual"][1:] == ("八百标兵", 185.0)
    assert set(vc) == {("habitual", "ban")}
    plan = plan_study(vcmrt=[VcmrtItem("v1-habitual-ban-dan", "habitual", 190.0, 1, "ban", "dan")],
                      dam=dam_items(rates={"habitual": 190.0, "fast": 286.0}),
                      real_dam=dam, real_vcmrt=vc)
    m = plan.manifest
    assert m["vcmrt"][0]["reference_kind"] == "real"
    assert [d["reference_kind"] for d in m["dam"]] == ["real", "synthetic"]
    assert m["dam"][0]["rate_spm"] == 185.0 and m["dam"][0]["text"] == "八百标兵"
    assert "no real video was given for them" in m["reference_note"]


def test_real_errors(tmp_path):
    with pytest.raises(ParameterError, match="does not exist"):
        find_real(tmp_path / "nope", rates={"habitual": 190.0})
    with pytest.raises(ParameterError, match="no real videos found"):
        find_real(tmp_path, rates={"habitual": 190.0})
    write_clip(tmp_path / "one.mp4", 0)
    with pytest.raises(ParameterError, match="no text"):
        find_real(tmp_path / "one.mp4", rates={"habitual": 190.0})
    dam, _ = find_real(tmp_path / "one.mp4", rates={"habitual": 190.0}, real_text="ba ba")
    assert dam["habitual"][1] == "ba ba"


def _mulberry32(a):
    """The page's generator (study.js), in Python: same 32-bit arithmetic."""
    def draw():
        nonlocal a
        a = (a + 0x6D2B79F5) & 0xFFFFFFFF
        t = a
        t = ((t ^ (t >> 15)) * (t | 1)) & 0xFFFFFFFF
        t ^= (t + (((t ^ (t >> 7)) * (t | 61)) & 0xFFFFFFFF)) & 0xFFFFFFFF
        return ((t ^ (t >> 14)) & 0xFFFFFFFF) / 4294967296
    return draw


def _viewer_order(manifest, viewer):
    """Item order and target sides the page draws for a viewer: seed = study seed XOR FNV-1a(viewer)."""
    h = 0x811C9DC5
    for ch in viewer:
        h = ((h ^ ord(ch)) * 0x01000193) & 0xFFFFFFFF
    seed = (manifest["seed"] ^ h) & 0xFFFFFFFF
    rand = _mulberry32(seed)

    def shuffle(items):
        a = list(items)
        for i in range(len(a) - 1, 0, -1):
            j = int(rand() * (i + 1))
            a[i], a[j] = a[j], a[i]
        return a

    dam = [it["id"] for it in shuffle(manifest["dam"])]
    vc = [(it["id"], rand() < 0.5) for it in shuffle(manifest["vcmrt"])]
    practice = [(it["id"], rand() < 0.5) for it in manifest["practice"]["vcmrt"]]   # drawn after the scored
    return seed, dam, practice + vc


@contextlib.contextmanager
def study_page(folder):
    """The study's ``index.html`` open in headless Chromium (downloads accepted), and the page errors seen."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_context(accept_downloads=True).new_page()
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto((Path(folder) / "index.html").as_uri())
            yield page, errors
        finally:
            browser.close()


def set_fast_clips(page):
    page.evaluate("document.querySelectorAll('video').forEach(v => { v.defaultPlaybackRate = 4; })")


def take_study(folder, answer_vcmrt, dam_rating, viewer="viewer 1", other_viewer="viewer 2", reload_after=2,
               wait_s=None, replays=None):
    """Open the study in headless Chromium, answer every item, return the downloaded CSV's path.

    The clips play at 4x (the videos' defaultPlaybackRate) to keep the test short; the page's
    logic (each clip must end before the answer opens) is unchanged. After ``reload_after``
    answered items the page is reloaded, as a viewer's browser might be: the study must resume.
    ``wait_s[item]`` seconds pass between the answer opening and the pick (VCMRT) or the
    first rating (DAM), and again before Next; ``replays[item]`` times "Play again" is pressed
    (each replay played through). Returns, per trial shown, what the test did and saw.
    """
    wait_s, replays = wait_s or {}, replays or {}
    m = read_manifest(folder)
    features = list(m["features"])
    vcmrt_items = m["vcmrt"] + m["practice"]["vcmrt"]
    practice_ids = {it["id"] for it in m["practice"]["vcmrt"] + m["practice"]["dam"]}
    out = folder.parent / f"responses-{viewer.replace(' ', '_')}.csv"
    with study_page(folder) as (page, errors):
        assert page.is_visible("#reference-note") and page.is_visible("#carrier-note")
        assert page.is_visible("#practice-intro")
        set_fast_clips(page)
        assert page.is_disabled("#start")                 # no viewer ID yet
        page.fill("#viewer", other_viewer)
        other_seed = page.text_content("#seed-line")
        page.fill("#viewer", viewer)
        seed_line = page.text_content("#seed-line")
        page.click("#start")
        shown = []
        n_steps = len(m["vcmrt"]) + len(m["dam"]) + len(practice_ids)
        for step in range(n_steps):
            if step == reload_after:
                page.reload()
                set_fast_clips(page)
                page.fill("#viewer", viewer)
                page.click("#start")
                assert page.is_visible("#resumed")
                assert f"your {reload_after} answered" in page.text_content("#resumed")
            page.wait_for_selector("#vcmrt:not([hidden]), #dam:not([hidden])", timeout=10000)
            test = "dam" if page.is_visible("#dam") else "vcmrt"
            x = test[0]
            page.wait_for_selector(f"#{x}-answer:not([disabled])", timeout=20000)
            opened = time.monotonic()
            if test == "dam":
                ref = page.get_attribute("#d-ref", "src")
                item = next(it for it in m["dam"] + m["practice"]["dam"] if it["reference"] == ref)
            else:
                src_a = page.get_attribute("#v-a", "src")
                src_b = page.get_attribute("#v-b", "src")
                item = next(it for it in vcmrt_items
                            if {src_a, src_b} == {it["clips"]["target"], it["clips"]["foil"]}
                            and page.get_attribute("#v-ref", "src") == it["reference"])
            note = page.text_content("#practice-note") if page.is_visible("#practice-note") else ""
            for _ in range(replays.get(item["id"], 0)):
                page.click(f"#{x}-replay")
                page.wait_for_function(f"document.getElementById('{x}-status').textContent === "
                                       f"{json.dumps(m['strings']['status.played'])}", timeout=20000)
            delay = wait_s.get(item["id"], 0.0)
            time.sleep(delay)
            if test == "dam":
                assert page.is_disabled("#d-next")
                picked = None
                for f in features:
                    page.fill(f"#d-{f}", str(dam_rating[item["id"]][f]))
                a_is_target = None
            else:
                correct, rating = answer_vcmrt[item["id"]]
                a_is_target = src_a == item["clips"]["target"]
                picked = time.monotonic() - opened          # the page's clock runs from earlier to later
                page.check("#v-pick-a" if a_is_target == correct else "#v-pick-b")
                assert page.is_disabled("#v-next")           # no rating yet
                page.fill("#v-rating", str(rating))
            time.sleep(delay)
            elapsed = time.monotonic() - opened
            page.click(f"#{x}-next")
            shown.append({"test": test, "item": item["id"], "a_is_target": a_is_target, "note": note,
                          "picked_s": picked, "elapsed_s": elapsed, "practice": item["id"] in practice_ids})
        page.wait_for_selector("#done:not([hidden])", timeout=10000)
        with page.expect_download() as dl:
            page.click("#download")
        dl.value.save_as(out)
        name = dl.value.suggested_filename
        assert not errors, errors
    return out, name, shown, (seed_line, other_seed)


@pytest.mark.browser
def test_browser_end_to_end(small_study):
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed at /usr/bin/chromium (apt-get install chromium)")
    m = read_manifest(small_study)
    ids = [it["id"] for it in m["vcmrt"]]
    (p_vcmrt,), (p_dam,) = ([it["id"] for it in m["practice"][t]] for t in ("vcmrt", "dam"))
    d_id = m["dam"][0]["id"]
    # right, wrong, right with the ratings below; the practice answered so that it would show if it were scored
    answers = {ids[0]: (True, 90), ids[1]: (False, 70), ids[2]: (True, 65), p_vcmrt: (True, 100)}
    assert [by["syllables"] for by in m["vcmrt"]] == [1, 1, 2]
    dam_rating = {d_id: {f: 50 + 5 * i for i, f in enumerate(DAM_FEATURES)}, p_dam: dict.fromkeys(DAM_FEATURES, 0)}
    csv_path, name, shown, (seed_line, other_seed) = take_study(
        small_study, answers, dam_rating, wait_s={ids[1]: 0.4, d_id: 0.3}, replays={ids[0]: 2, d_id: 1})
    assert name.startswith("lipcal-viewer_1-seed") and name.endswith(".csv")
    rows = read_responses(csv_path)
    assert len(rows) == (1 + 6) + (3 + 6)                   # practice: 1 VCMRT + 6 DAM rows; then the scored
    # rows come in the order shown: the practice opens each test, and is marked on the page and in the CSV
    assert [s["item"] for s in shown] == [p_dam, d_id, p_vcmrt, *[s["item"] for s in shown[3:]]]
    assert [r.item for r in rows if r.test == "vcmrt"] == [s["item"] for s in shown if s["test"] == "vcmrt"]
    assert [s["practice"] for s in shown] == [True, False, True, False, False, False]
    assert shown[0]["note"] == shown[2]["note"] == m["strings"]["practice.note"]
    assert shown[1]["note"] == shown[3]["note"] == m["strings"]["practice.over"]
    assert shown[4]["note"] == ""
    assert {r.item for r in rows if r.practice} == {p_vcmrt, p_dam}
    # per trial: its position, the side of the target, the replays, the response time
    by_trial = {}
    for r in rows:
        by_trial.setdefault(r.trial, []).append(r)
    assert sorted(by_trial) == list(range(1, len(shown) + 1))
    for k, s in enumerate(shown, start=1):
        trial_rows = by_trial[k]
        assert {r.item for r in trial_rows} == {s["item"]} and len(trial_rows) == (6 if s["test"] == "dam" else 1)
        assert len({(r.rt_ms, r.choice_ms, r.replays, r.target_side) for r in trial_rows}) == 1   # shared
        r = trial_rows[0]
        assert r.lang == "en"
        assert r.replays == {ids[0]: 2, d_id: 1}.get(s["item"], 0)
        if s["test"] == "vcmrt":
            assert r.target_side == ("A" if s["a_is_target"] else "B")
            # the page's clock starts when the answer opens, a little before the test sees it open
            assert s["picked_s"] * 1000 <= r.choice_ms <= r.rt_ms
            assert s["elapsed_s"] * 1000 <= r.rt_ms <= s["elapsed_s"] * 1000 + 3000
        else:
            assert r.target_side == "" and r.choice_ms is None
            assert s["elapsed_s"] * 1000 <= r.rt_ms <= s["elapsed_s"] * 1000 + 3000
    order_shown = [s["item"] for s in shown]
    assert by_trial[order_shown.index(ids[1]) + 1][0].rt_ms >= 800              # waited 2 x 0.4 s
    assert by_trial[order_shown.index(ids[1]) + 1][0].choice_ms >= 400
    assert by_trial[order_shown.index(d_id) + 1][0].rt_ms >= 600                # waited 2 x 0.3 s
    # the scores leave the practice out
    s = score_responses(rows)
    assert s.n_practice == 7 and s.n_vcmrt == 3 and s.n_dam == 6
    by_id = {it["id"]: it for it in m["vcmrt"]}
    for n in ("1", "2"):
        its = [i for i in ids if str(by_id[i]["syllables"]) == n]
        num = sum(by_id[i]["weight"] * (answers[i][1] if answers[i][0] else 0) for i in its)
        den = sum(by_id[i]["weight"] for i in its)
        assert s.vcmrt["habitual"][n] == pytest.approx(num / den, rel=1e-12)
    for f, r in dam_rating[d_id].items():
        assert s.dam["habitual"][f] == {"mean": r, "sd": None}
    # the order seed is the viewer's: shown on the page, in the file name; another viewer gets another
    seed = seed_line.rsplit(" ", 1)[1]
    assert name == f"lipcal-viewer_1-seed{seed}.csv"
    assert other_seed.rsplit(" ", 1)[1] != seed
    # and the order (and which side shows the target) is the one the seed gives: reproducible
    expected_seed, _, order = _viewer_order(m, "viewer 1")
    assert int(seed) == expected_seed
    assert [(s["item"], s["a_is_target"]) for s in shown if s["test"] == "vcmrt"] == order


# Latin-letter words a Chinese page may show: test names, letters of the choices, the file format, the
# carrier's pinyin, the program's name, the viewer ID typed and the file name made of it
ALLOWED_LATIN = re.compile(r"VCMRT|DAM|CSV|lipcal-zh_viewer-seed\d+\.csv|zh viewer|lipcal|\bba\b|\b[AB]\b")


def latin_words(text):
    return re.findall(r"[A-Za-z]{2,}", ALLOWED_LATIN.sub(" ", text))


@pytest.mark.browser
def test_chinese_interface(chinese_study):
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed at /usr/bin/chromium (apt-get install chromium)")
    zh = STRINGS["zh"]
    m = read_manifest(chinese_study)
    assert m["lang"] == "zh" and m["title"] == zh["study.title"] and m["reference_note"] == zh["note.synthetic"]
    seen = []
    with study_page(chinese_study) as (page, errors):
        assert page.title() == zh["page.title"]
        assert page.get_attribute("html", "lang") == "zh-Hans"
        set_fast_clips(page)
        page.fill("#viewer", "zh viewer")
        seen.append(page.inner_text("body"))
        assert page.text_content("#start") == zh["button.start"]
        assert page.text_content("#title") == zh["study.title"]
        assert page.text_content("#carrier-note") == zh["intro.carrier"].replace("{carrier}", "ba ___ ba")
        assert page.text_content("#practice-intro") == zh["intro.practice"].replace("{n}", "1")
        page.click("#start")
        for _ in range(4):
            page.wait_for_selector("#vcmrt:not([hidden]), #dam:not([hidden])", timeout=10000)
            x = "d" if page.is_visible("#dam") else "v"
            page.wait_for_selector(f"#{x}-answer:not([disabled])", timeout=20000)
            seen.append(page.inner_text("body"))
            assert page.text_content(f"#{x}-status") == zh["status.played"]
            assert page.text_content(f"#{x}-replay") == zh["button.replay"]
            assert page.text_content(f"#{x}-ref-caption") == zh["caption.reference_synthetic"]
            if x == "d":
                assert page.text_content("#d-features").startswith(zh["feature.speed"])
                for f in m["features"]:
                    page.fill(f"#d-{f}", "60")
            else:
                assert zh["vcmrt.question"] in page.inner_text("#v-answer")
                page.check("#v-pick-a")
                page.fill("#v-rating", "80")
            page.click(f"#{x}-next")
        page.wait_for_selector("#done:not([hidden])", timeout=10000)
        seen.append(page.inner_text("body"))
        assert page.text_content("#download") == zh["button.download"]
        with page.expect_download() as dl:
            page.click("#download")
        dl.value.save_as(chinese_study.parent / "zh.csv")
        assert not errors, errors
    # every screen the viewer saw is in Chinese: no English word left
    for text in seen:
        assert re.search(r"[\u4e00-\u9fff]", text)
        assert latin_words(text) == [], (latin_words(text), text)
    rows = read_responses(chinese_study.parent / "zh.csv")   # the same CSV, whatever the language
    assert {r.lang for r in rows} == {"zh"} and len(rows) == 2 * (1 + 6)


@pytest.mark.browser
def test_page_works_from_a_static_server(small_study):
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed at /usr/bin/chromium (apt-get install chromium)")
    import functools
    import http.server
    import threading

    from playwright.sync_api import sync_playwright

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(small_study)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            try:
                page = browser.new_page()
                errors, requests = [], []
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.on("request", lambda r: requests.append(r.url))
                page.goto(f"http://127.0.0.1:{server.server_address[1]}/index.html")
                page.evaluate("document.querySelectorAll('video').forEach(v => { v.defaultPlaybackRate = 4; })")
                page.fill("#viewer", "served")
                page.click("#start")
                # the first item's clips load and play through over HTTP
                page.wait_for_selector("#d-answer:not([disabled]), #v-answer:not([disabled])", timeout=20000)
                assert not errors, errors
                assert page.is_hidden("#error")
                # nothing is fetched from anywhere but the study's own server
                assert all(u.startswith(f"http://127.0.0.1:{server.server_address[1]}/") for u in requests), requests
            finally:
                browser.close()
    finally:
        server.shutdown()
        server.server_close()


def test_a_clip_that_cannot_be_made_is_named(tmp_path):
    # a DAM text the synthesizer refuses: the error names the clip, and nothing is left behind
    with pytest.raises(ParameterError, match=r"clip 'abc1x'.*\(reference\)"):
        make_study(tmp_path / "study", dam_text="abc1x", pairs=[("ban", "dan")], n_double=0, n_triple=0,
                   rates={"fast": 286.0})
    assert list(tmp_path.iterdir()) == []
