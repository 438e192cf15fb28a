"""The study folder and a real browser: headless Chromium takes the study, downloads the CSV, we score it."""

import json
from pathlib import Path

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.evaluate.distance import item_weight
from lipcal.evaluate.items import DAM_FEATURES, VcmrtItem, dam_items, vcmrt_items
from lipcal.evaluate.score import read_responses, score_responses
from lipcal.evaluate.study import SYNTHETIC_NOTE, find_real, plan_study, write_page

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
    """A study of 3 VCMRT items and 2 DAM items, clips drawn by write_clip."""
    folder = tmp_path_factory.mktemp("study") / "study"
    rates = {"habitual": 190.0, "fast": 286.0}
    v = [it for it in vcmrt_items(pairs=[("ban", "dan"), ("zai", "zhai")], n_double=1, n_triple=0,
                                  rates=rates, seed=1) if it.rate == "habitual"]
    plan = plan_study(vcmrt=v, dam=dam_items(rates=rates), seed=5)
    write_page(folder, plan.manifest)
    (folder / "stimuli").mkdir()
    for k, stim in enumerate(plan.stimuli):
        write_clip(folder / stim.file, k)
    return folder


def test_plan_shares_clips_and_says_the_reference_is_synthetic(small_study):
    m = read_manifest(small_study)
    assert m["format"] == "lipcal-study" and m["seed"] == 5
    assert m["reference_note"] == SYNTHETIC_NOTE
    assert len(m["vcmrt"]) == 3 and len(m["dam"]) == 2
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


def test_real_folder_layout(tmp_path):
    (tmp_path / "habitual" / "vcmrt").mkdir(parents=True)
    write_clip(tmp_path / "habitual" / "video.mp4", 0)
    (tmp_path / "habitual" / "truth.json").write_text(json.dumps({"text": "八百标兵", "rate": 185.0}))
    write_clip(tmp_path / "habitual" / "vcmrt" / "ban.mp4", 1)
    dam, vc = find_real(tmp_path, rates={"habitual": 190.0, "fast": 286.0})
    assert dam["habitual"][1:] == ("八百标兵", 185.0)
    assert set(vc) == {("habitual", "ban")}
    plan = plan_study(vcmrt=[VcmrtItem("v1-habitual-ban-dan", "habitual", 190.0, 1, "ban", "dan")], dam=dam_items(rates={"habitual": 190.0, "fast": 286.0}),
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


def take_study(folder, answer_vcmrt, dam_rating, viewer="viewer 1"):
    """Open the study in headless Chromium, answer every item, return the downloaded CSV's path."""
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
            assert page.is_visible("#reference-note")
            page.fill("#viewer", viewer)
            page.click("#start")
            shown = []
            for _ in range(len(m["vcmrt"]) + len(m["dam"])):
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
                shown.append(item["id"])
                correct, rating = answer_vcmrt[item["id"]]
                a_is_target = src_a == item["clips"]["target"]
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
    return out, name, shown


@pytest.mark.browser
def test_browser_end_to_end(small_study):
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed at /usr/bin/chromium (apt-get install chromium)")
    m = read_manifest(small_study)
    ids = [it["id"] for it in m["vcmrt"]]
    # right, wrong, right with the ratings below
    answers = {ids[0]: (True, 90), ids[1]: (False, 70), ids[2]: (True, 65)}
    dam_rating = {f: 50 + 5 * i for i, f in enumerate(DAM_FEATURES)}
    csv_path, name, shown = take_study(small_study, answers, dam_rating)
    assert name.startswith("lipcal-viewer_1-seed") and name.endswith(".csv")
    rows = read_responses(csv_path)
    assert len(rows) == 3 + 6 * 2
    # rows come in the order shown
    assert [r.item for r in rows if r.test == "vcmrt"] == shown
    s = score_responses(rows)
    by_id = {it["id"]: it for it in m["vcmrt"]}
    for n in ("1", "2"):
        its = [i for i in ids if str(by_id[i]["syllables"]) == n]
        num = sum(by_id[i]["weight"] * (answers[i][1] if answers[i][0] else 0) for i in its)
        den = sum(by_id[i]["weight"] for i in its)
        assert s.vcmrt["habitual"][n] == pytest.approx(num / den, rel=1e-12)
    for rate in ("habitual", "fast"):
        for f, r in dam_rating.items():
            assert s.dam[rate][f] == {"mean": r, "sd": None}
    # another viewer sees another order (seeded by the viewer ID), same items
    _, name2, shown2 = take_study(small_study, answers, dam_rating, viewer="viewer 2")
    assert sorted(shown2) == sorted(shown) and name2 != name
