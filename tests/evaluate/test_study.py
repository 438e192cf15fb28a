"""The study folder and a real browser: headless Chromium takes the study, downloads the CSV, we score it."""

import json
from pathlib import Path

import numpy as np
import pytest

from lipcal.errors import ParameterError, VideoError
from lipcal.evaluate.distance import item_weight
from lipcal.evaluate.items import DAM_FEATURES, VcmrtItem, dam_items
from lipcal.evaluate.score import read_responses, score_responses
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
    """A rendered study: 3 VCMRT items (2 pairs, 1 double) at one rate and 1 DAM item, reference synthetic."""
    folder = tmp_path_factory.mktemp("study") / "study"
    result = make_study(folder, pairs=[("ban", "dan"), ("zai", "zhai")], n_double=1, n_triple=0,
                        rates={"habitual": 190.0}, seed=5)
    assert result.n_vcmrt == 3 and result.n_dam == 1 and result.reference_kind == "synthetic"
    # the default profile against itself: said plainly
    assert len(result.warnings) == 1 and "identical" in result.warnings[0]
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
    return seed, dam, vc


def take_study(folder, answer_vcmrt, dam_rating, viewer="viewer 1", other_viewer="viewer 2", reload_after=2):
    """Open the study in headless Chromium, answer every item, return the downloaded CSV's path.

    The clips play at 4x (the videos' defaultPlaybackRate) to keep the test short; the page's
    logic (each clip must end before the answer opens) is unchanged. After ``reload_after``
    answered items the page is reloaded, as a viewer's browser might be: the study must resume.
    """
    from playwright.sync_api import sync_playwright

    m = read_manifest(folder)
    features = list(m["features"])
    out = folder.parent / f"responses-{viewer.replace(' ', '_')}.csv"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_context(accept_downloads=True).new_page()
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto((folder / "index.html").as_uri())
            assert page.is_visible("#reference-note") and page.is_visible("#carrier-note")
            page.evaluate("document.querySelectorAll('video').forEach(v => { v.defaultPlaybackRate = 4; })")
            assert page.is_disabled("#start")                 # no viewer ID yet
            page.fill("#viewer", other_viewer)
            other_seed = page.text_content("#seed-line")
            page.fill("#viewer", viewer)
            seed_line = page.text_content("#seed-line")
            page.click("#start")
            shown = []
            for step in range(len(m["vcmrt"]) + len(m["dam"])):
                if step == reload_after:
                    page.reload()
                    page.evaluate("document.querySelectorAll('video').forEach(v => { v.defaultPlaybackRate = 4; })")
                    page.fill("#viewer", viewer)
                    page.click("#start")
                    assert page.is_visible("#resumed")
                    assert f"your {reload_after} answered" in page.text_content("#resumed")
                page.wait_for_selector("#vcmrt:not([hidden]), #dam:not([hidden])", timeout=10000)
                if page.is_visible("#dam"):
                    page.wait_for_selector("#d-answer:not([disabled])", timeout=20000)
                    assert page.is_disabled("#d-next")
                    for f in features:
                        page.fill(f"#d-{f}", str(dam_rating[f]))
                    page.click("#d-next")
                    continue
                # the choice opens only after the clips have played
                page.wait_for_selector("#v-answer:not([disabled])", timeout=20000)
                src_a = page.get_attribute("#v-a", "src")
                src_b = page.get_attribute("#v-b", "src")
                item = next(it for it in m["vcmrt"]
                            if {src_a, src_b} == {it["clips"]["target"], it["clips"]["foil"]}
                            and page.get_attribute("#v-ref", "src") == it["reference"])
                correct, rating = answer_vcmrt[item["id"]]
                a_is_target = src_a == item["clips"]["target"]
                shown.append((item["id"], a_is_target))
                page.check("#v-pick-a" if a_is_target == correct else "#v-pick-b")
                assert page.is_disabled("#v-next")           # no rating yet
                page.fill("#v-rating", str(rating))
                page.click("#v-next")
            page.wait_for_selector("#done:not([hidden])", timeout=10000)
            with page.expect_download() as dl:
                page.click("#download")
            dl.value.save_as(out)
            name = dl.value.suggested_filename
            assert not errors, errors
        finally:
            browser.close()
    return out, name, shown, (seed_line, other_seed)


@pytest.mark.browser
def test_browser_end_to_end(small_study):
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed at /usr/bin/chromium (apt-get install chromium)")
    m = read_manifest(small_study)
    ids = [it["id"] for it in m["vcmrt"]]
    # right, wrong, right with the ratings below
    answers = {ids[0]: (True, 90), ids[1]: (False, 70), ids[2]: (True, 65)}
    assert [by["syllables"] for by in m["vcmrt"]] == [1, 1, 2]
    dam_rating = {f: 50 + 5 * i for i, f in enumerate(DAM_FEATURES)}
    csv_path, name, shown, (seed_line, other_seed) = take_study(small_study, answers, dam_rating)
    assert name.startswith("lipcal-viewer_1-seed") and name.endswith(".csv")
    rows = read_responses(csv_path)
    assert len(rows) == 3 + 6
    # rows come in the order shown
    assert [r.item for r in rows if r.test == "vcmrt"] == [i for i, _ in shown]
    s = score_responses(rows)
    by_id = {it["id"]: it for it in m["vcmrt"]}
    for n in ("1", "2"):
        its = [i for i in ids if str(by_id[i]["syllables"]) == n]
        num = sum(by_id[i]["weight"] * (answers[i][1] if answers[i][0] else 0) for i in its)
        den = sum(by_id[i]["weight"] for i in its)
        assert s.vcmrt["habitual"][n] == pytest.approx(num / den, rel=1e-12)
    for f, r in dam_rating.items():
        assert s.dam["habitual"][f] == {"mean": r, "sd": None}
    # the order seed is the viewer's: shown on the page, in the file name; another viewer gets another
    seed = seed_line.rsplit(" ", 1)[1]
    assert name == f"lipcal-viewer_1-seed{seed}.csv"
    assert other_seed.rsplit(" ", 1)[1] != seed
    # and the order (and which side shows the target) is the one the seed gives: reproducible
    expected_seed, _, order = _viewer_order(m, "viewer 1")
    assert int(seed) == expected_seed
    assert shown == order


def test_make_study_from_the_sample_videos(tmp_path, sample_videos):
    # the bundled layout: <rate>/video.mp4 with truth.json (text, rate); an H.264+AAC file with its own time base
    out = tmp_path / "study"
    r = make_study(out, real=sample_videos, pairs=[("ban", "dan")], n_double=0, n_triple=0,
                   rates={"fast": 286.0})
    m = read_manifest(out)
    truth = json.loads((sample_videos / "fast" / "truth.json").read_text(encoding="utf-8"))
    dam = m["dam"][0]
    assert (dam["reference_kind"], dam["text"], dam["rate_spm"]) == ("real", truth["text"], truth["rate"])
    assert r.reference_kind == "mixed"          # VCMRT references are synthetic: no vcmrt/ clips there
    assert r.warnings                           # ... from the profile under test
    import av

    with av.open(str(out / dam["reference"])) as c:
        v = c.streams.video[0]
        assert (v.width, v.height) == (320, 240) and c.streams.audio == ()
        n = sum(1 for _ in c.decode(v))
    with av.open(str(sample_videos / "fast" / "video.mp4")) as c:
        n_src = sum(1 for _ in c.decode(c.streams.video[0]))
    assert n == n_src                           # every frame kept, none doubled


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
