/* lipcal study page: runs the VCMRT and DAM flows from window.LIPCAL_STUDY (study-data.js)
   and saves the answers as a CSV download. No network: everything is beside this file.
   Every visible string comes from S.strings (lipcal/evaluate/strings.py), in the study's language. */
(function () {
  "use strict";
  var COLUMNS = ["viewer", "test", "item", "rate", "syllables", "target", "foil", "chosen", "rating", "feature",
    "practice", "trial", "target_side", "rt_ms", "choice_ms", "replays", "lang"];
  var S = window.LIPCAL_STUDY;
  var $ = function (id) { return document.getElementById(id); };

  function fail(msg) { var e = $("error"); e.textContent = msg; e.hidden = false; }
  if (!S || S.format !== "lipcal-study" || !S.strings) {
    fail($("error").getAttribute("data-no-data"));
    return;
  }
  // a string of the study's language, its {name} placeholders filled from vals
  function T(key, vals) {
    var s = S.strings[key];
    if (s === undefined) { return key; }
    return s.replace(/\{(\w+)\}/g, function (m, k) { return vals && vals[k] !== undefined ? String(vals[k]) : m; });
  }
  var now = function () { return window.performance && performance.now ? performance.now() : Date.now(); };
  var practice = S.practice || { vcmrt: [], dam: [] };

  // ---- seeded order: FNV-1a of the viewer ID mixed with the study seed, then mulberry32
  function fnv1a(text) {
    var h = 0x811c9dc5;
    for (var i = 0; i < text.length; i++) { h ^= text.charCodeAt(i); h = Math.imul(h, 0x01000193) >>> 0; }
    return h >>> 0;
  }
  function mulberry32(a) {
    return function () {
      a = (a + 0x6D2B79F5) >>> 0; var t = a;
      t = Math.imul(t ^ (t >>> 15), t | 1); t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
      return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
    };
  }
  function shuffle(list, rand) {
    var a = list.slice();
    for (var i = a.length - 1; i > 0; i--) { var j = Math.floor(rand() * (i + 1)); var t = a[i]; a[i] = a[j]; a[j] = t; }
    return a;
  }
  function viewerSeed(viewer) { return ((S.seed >>> 0) ^ fnv1a(viewer)) >>> 0; }

  // ---- state; trial: the shown trial's timing (ms since page load) and replays
  var viewer = "", seed = 0, steps = [], pos = 0, answers = [], played = false;
  var trial = null;

  $("title").textContent = S.title || T("study.title");
  if (S.reference_note) { $("reference-note").textContent = S.reference_note; $("reference-note").hidden = false; }
  if (S.carrier) {
    $("carrier-note").textContent = T("intro.carrier", { carrier: S.carrier.replace("X", "___") });
    $("carrier-note").hidden = false;
  }
  $("counts").textContent = T("intro.counts", { n_vcmrt: S.vcmrt.length, n_dam: S.dam.length });
  var nPractice = Math.max(practice.vcmrt.length, practice.dam.length);
  if (nPractice) { $("practice-intro").textContent = T("intro.practice", { n: nPractice }); $("practice-intro").hidden = false; }
  $("viewer").addEventListener("input", function () {
    viewer = $("viewer").value.trim();
    $("start").disabled = viewer.length === 0;
    $("seed-line").textContent = viewer ? T("intro.seed", { seed: viewerSeed(viewer) }) : "";
  });
  $("start").addEventListener("click", start);

  function start() {
    viewer = $("viewer").value.trim();
    if (!viewer) { return; }
    seed = viewerSeed(viewer);
    var rand = mulberry32(seed);
    var dam = shuffle(S.dam, rand).map(function (it) { return { kind: "dam", item: it, practice: false }; });
    var vc = shuffle(S.vcmrt, rand).map(function (it) {
      return { kind: "vcmrt", item: it, practice: false, targetIsA: rand() < 0.5 };
    });
    // practice trials open each test, in the manifest's order; their sides are drawn after the scored ones,
    // so that a seed gives the same scored order with or without practice
    var pDam = practice.dam.map(function (it) { return { kind: "dam", item: it, practice: true }; });
    var pVc = practice.vcmrt.map(function (it) { return { kind: "vcmrt", item: it, practice: true, targetIsA: rand() < 0.5 }; });
    steps = pDam.concat(dam, pVc, vc);
    pos = 0; answers = [];
    var kept = load();
    if (kept) {
      pos = kept.pos; answers = kept.answers;
      $("resumed").textContent = T("resumed", { n: pos });
      $("resumed").hidden = false;
    }
    $("intro").hidden = true;
    window.addEventListener("beforeunload", warnUnsaved);
    show();
  }

  // ---- progress kept in the browser (localStorage), so that a reload does not lose answers
  function storeKey() { return "lipcal-study:" + S.id + ":" + seed + ":" + viewer; }
  function load() {
    try {
      var raw = window.localStorage.getItem(storeKey());
      if (!raw) { return null; }
      var st = JSON.parse(raw);
      if (st.n !== steps.length || !(st.pos >= 0 && st.pos <= steps.length) || !Array.isArray(st.answers)) { return null; }
      return st;
    } catch (e) { return null; }
  }
  function save() {
    try { window.localStorage.setItem(storeKey(), JSON.stringify({ n: steps.length, pos: pos, answers: answers })); }
    catch (e) { /* storage unavailable (private mode): answers live until the page is closed */ }
  }

  // ---- playing clips in turn
  var sequenceToken = 0;
  function playInTurn(videos, status, onDone) {
    var token = ++sequenceToken;
    videos.forEach(function (v) { v.pause(); v.currentTime = 0; v.parentNode.classList.remove("playing"); });
    function next(i) {
      if (token !== sequenceToken) { return; }
      if (i >= videos.length) { status.textContent = T("status.played"); onDone(); return; }
      var v = videos[i];
      v.parentNode.classList.add("playing");
      status.textContent = T("status.playing", { clip: v.parentNode.querySelector("figcaption").textContent });
      var finished = false;
      var done = function () {
        if (finished) { return; }
        finished = true;
        v.removeEventListener("ended", done);
        v.parentNode.classList.remove("playing");
        next(i + 1);
      };
      v.addEventListener("ended", done);
      v.currentTime = 0;
      var p = v.play();
      if (p && p.catch) {
        p.catch(function (err) {
          if (token === sequenceToken) { fail(T("error.play", { src: v.getAttribute("src"), message: err.message })); }
        });
      }
    }
    next(0);
  }
  function setSrc(video, src) {
    video.onerror = function () { fail(T("error.load", { src: src })); };
    video.setAttribute("src", src);
    video.load();
  }

  function show() {
    ["vcmrt", "dam", "done"].forEach(function (id) { $(id).hidden = true; });
    if (pos > 0 && answers.length) { window.scrollTo(0, 0); }
    if (pos >= steps.length) { finish(); return; }
    var step = steps[pos];
    played = false;
    trial = { opened: null, picked: null, replays: 0 };
    var note = $("practice-note");
    var prev = pos > 0 ? steps[pos - 1] : null;
    if (step.practice) { note.textContent = T("practice.note"); note.hidden = false; }
    else if (prev && prev.practice && prev.kind === step.kind) { note.textContent = T("practice.over"); note.hidden = false; }
    else { note.hidden = true; }
    if (step.kind === "vcmrt") { showVcmrt(step); } else { showDam(step); }
  }
  // the answer opens when the clips have first played through: response times count from then
  function answerOpened() { played = true; if (trial.opened === null) { trial.opened = now(); } }
  function progressText(step) {
    var same = steps.filter(function (s) { return s.kind === step.kind && s.practice === step.practice; });
    var k = steps.slice(0, pos + 1).filter(function (s) { return s.kind === step.kind && s.practice === step.practice; }).length;
    return T(step.practice ? "progress.practice" : "progress", { k: k, n: same.length });
  }
  function refCaption(it) {
    return T(it.reference_kind === "real" ? "caption.reference_real" : "caption.reference_synthetic");
  }
  // the columns every row of a trial shares
  function trialFields(step) {
    var t = now();
    return { practice: step.practice ? 1 : 0, trial: pos + 1, lang: S.lang || "en", replays: trial.replays,
      rt_ms: trial.opened === null ? "" : Math.round(t - trial.opened),
      choice_ms: trial.opened === null || trial.picked === null ? "" : Math.round(trial.picked - trial.opened) };
  }
  function withFields(row, fields) { Object.keys(fields).forEach(function (k) { row[k] = fields[k]; }); return row; }

  // ---- VCMRT
  function showVcmrt(step) {
    var it = step.item;
    $("v-progress").textContent = progressText(step);
    $("v-ref-caption").textContent = refCaption(it);
    setSrc($("v-ref"), it.reference);
    setSrc($("v-a"), step.targetIsA ? it.clips.target : it.clips.foil);
    setSrc($("v-b"), step.targetIsA ? it.clips.foil : it.clips.target);
    $("v-pick-a").checked = false; $("v-pick-b").checked = false; $("v-rating").value = "";
    $("v-answer").disabled = true; $("v-next").disabled = true;
    $("vcmrt").hidden = false;
    runVcmrt();
  }
  function runVcmrt() {
    playInTurn([$("v-ref"), $("v-a"), $("v-b")], $("v-status"), function () { answerOpened(); $("v-answer").disabled = false; checkVcmrt(); });
  }
  function ratingOf(input) {
    var t = input.value.trim();
    if (t === "") { return null; }
    var x = Number(t);
    return isFinite(x) && x >= 0 && x <= 100 ? x : null;
  }
  function checkVcmrt() {
    var pick = $("v-pick-a").checked || $("v-pick-b").checked;
    $("v-next").disabled = !(played && pick && ratingOf($("v-rating")) !== null);
  }
  ["v-pick-a", "v-pick-b"].forEach(function (id) {
    $(id).addEventListener("change", function () { trial.picked = now(); checkVcmrt(); });   // the last pick counts
  });
  $("v-rating").addEventListener("input", checkVcmrt);
  $("v-replay").addEventListener("click", function () { trial.replays += 1; runVcmrt(); });
  $("v-next").addEventListener("click", function () {
    var step = steps[pos], it = step.item;
    var pickedA = $("v-pick-a").checked;
    var chosen = (pickedA === step.targetIsA) ? it.target : it.foil;
    answers.push(withFields({ viewer: viewer, test: "vcmrt", item: it.id, rate: it.rate, syllables: it.syllables,
      target: it.target, foil: it.foil, chosen: chosen, rating: ratingOf($("v-rating")), feature: "",
      target_side: step.targetIsA ? "A" : "B" }, trialFields(step)));
    pos += 1; save(); show();
  });

  // ---- DAM
  var featureInputs = {};
  Object.keys(S.features).forEach(function (code) {
    var row = document.createElement("p"); row.className = "feature";
    var label = document.createElement("label");
    var input = document.createElement("input");
    input.type = "number"; input.min = "0"; input.max = "100"; input.step = "1"; input.id = "d-" + code;
    input.addEventListener("input", checkDam);
    label.appendChild(document.createTextNode(T("feature." + code) + " "));
    label.appendChild(input); row.appendChild(label); $("d-features").appendChild(row);
    featureInputs[code] = input;
  });
  function showDam(step) {
    var it = step.item;
    $("d-progress").textContent = progressText(step);
    $("d-ref-caption").textContent = refCaption(it);
    setSrc($("d-ref"), it.reference);
    setSrc($("d-syn"), it.synthetic);
    Object.keys(featureInputs).forEach(function (c) { featureInputs[c].value = ""; });
    $("d-answer").disabled = true; $("d-next").disabled = true;
    $("dam").hidden = false;
    runDam();
  }
  function runDam() {
    playInTurn([$("d-ref"), $("d-syn")], $("d-status"), function () { answerOpened(); $("d-answer").disabled = false; checkDam(); });
  }
  function checkDam() {
    var ok = played && Object.keys(featureInputs).every(function (c) { return ratingOf(featureInputs[c]) !== null; });
    $("d-next").disabled = !ok;
  }
  $("d-replay").addEventListener("click", function () { trial.replays += 1; runDam(); });
  $("d-next").addEventListener("click", function () {
    var step = steps[pos], it = step.item, fields = trialFields(step);
    Object.keys(featureInputs).forEach(function (code) {
      answers.push(withFields({ viewer: viewer, test: "dam", item: it.id, rate: it.rate, syllables: it.syllables,
        target: "", foil: "", chosen: "", rating: ratingOf(featureInputs[code]), feature: code, target_side: "" },
        fields));
    });
    pos += 1; save(); show();
  });

  // ---- CSV
  function field(v) {
    var s = v === null || v === undefined ? "" : String(v);
    return /[",\r\n]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
  }
  function toCsv(rows) {
    var lines = [COLUMNS.join(",")];
    rows.forEach(function (r) { lines.push(COLUMNS.map(function (c) { return field(r[c]); }).join(",")); });
    return lines.join("\n") + "\n";
  }
  var saved = false;
  function warnUnsaved(e) { if (answers.length && !saved) { e.preventDefault(); e.returnValue = ""; } }
  function fileName() { return "lipcal-" + viewer.replace(/[^A-Za-z0-9_-]+/g, "_") + "-seed" + seed + ".csv"; }
  function finish() {
    $("practice-note").hidden = true;
    $("done").hidden = false;
    $("done-line").textContent = T("done.line", { n: answers.length, viewer: viewer, seed: seed, file: fileName() });
  }
  $("download").addEventListener("click", function () {
    var blob = new Blob([toCsv(answers)], { type: "text/csv" });
    var a = document.createElement("a");
    a.href = URL.createObjectURL(blob); a.download = fileName();
    document.body.appendChild(a); a.click(); document.body.removeChild(a);
    saved = true;
  });
})();
