/* lipcal study page: runs the VCMRT and DAM flows from window.LIPCAL_STUDY (study-data.js)
   and saves the answers as a CSV download. No network: everything is beside this file. */
(function () {
  "use strict";
  var COLUMNS = ["viewer", "test", "item", "rate", "syllables", "target", "foil", "chosen", "rating", "feature"];
  var S = window.LIPCAL_STUDY;
  var $ = function (id) { return document.getElementById(id); };

  function fail(msg) { var e = $("error"); e.textContent = msg; e.hidden = false; }
  if (!S || S.format !== "lipcal-study") {
    fail("study-data.js is missing or not a lipcal study; rebuild the study with 'lipcal eval make'.");
    return;
  }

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

  // ---- state
  var viewer = "", seed = 0, steps = [], pos = 0, answers = [], played = false;

  $("title").textContent = S.title || "Lip-animation study";
  if (S.reference_note) { $("reference-note").textContent = S.reference_note; $("reference-note").hidden = false; }
  if (S.carrier) {
    $("carrier-note").textContent = "In the matching test every clip says its syllables inside the phrase \u201c" +
      S.carrier.replace("X", "___") + "\u201d: watch the syllables in the gap.";
    $("carrier-note").hidden = false;
  }
  $("counts").textContent = S.vcmrt.length + " matching items and " + S.dam.length + " acceptability items.";
  $("viewer").addEventListener("input", function () {
    viewer = $("viewer").value.trim();
    $("start").disabled = viewer.length === 0;
    $("seed-line").textContent = viewer ? "Order seed for this viewer: " + viewerSeed(viewer) : "";
  });
  $("start").addEventListener("click", start);

  function start() {
    viewer = $("viewer").value.trim();
    if (!viewer) { return; }
    seed = viewerSeed(viewer);
    var rand = mulberry32(seed);
    var dam = shuffle(S.dam, rand).map(function (it) { return { kind: "dam", item: it }; });
    var vc = shuffle(S.vcmrt, rand).map(function (it) {
      return { kind: "vcmrt", item: it, targetIsA: rand() < 0.5 };
    });
    steps = dam.concat(vc);
    pos = 0; answers = [];
    var kept = load();
    if (kept) {
      pos = kept.pos; answers = kept.answers;
      $("resumed").textContent = "Welcome back: your " + pos + " answered item(s) were kept; continuing.";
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
      if (i >= videos.length) { status.textContent = "All clips played."; onDone(); return; }
      var v = videos[i];
      v.parentNode.classList.add("playing");
      status.textContent = "Playing " + v.parentNode.querySelector("figcaption").textContent + "...";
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
        p.catch(function (err) { if (token === sequenceToken) { fail("A clip could not be played (" + v.getAttribute("src") + "): " + err.message); } });
      }
    }
    next(0);
  }
  function setSrc(video, src) {
    video.onerror = function () { fail("Clip " + src + " could not be loaded; is the study folder complete?"); };
    video.setAttribute("src", src);
    video.load();
  }

  function show() {
    ["vcmrt", "dam", "done"].forEach(function (id) { $(id).hidden = true; });
    if (pos > 0 && answers.length) { window.scrollTo(0, 0); }
    if (pos >= steps.length) { finish(); return; }
    var step = steps[pos];
    played = false;
    if (step.kind === "vcmrt") { showVcmrt(step); } else { showDam(step); }
  }

  // ---- VCMRT
  function showVcmrt(step) {
    var it = step.item, n = steps.filter(function (s) { return s.kind === "vcmrt"; }).length;
    var k = steps.slice(0, pos + 1).filter(function (s) { return s.kind === "vcmrt"; }).length;
    $("v-progress").textContent = "(" + k + " of " + n + ")";
    $("v-ref-caption").textContent = it.reference_kind === "real" ? "Reference (real video)" :
      "Reference (synthesizer, reference profile)";
    setSrc($("v-ref"), it.reference);
    setSrc($("v-a"), step.targetIsA ? it.clips.target : it.clips.foil);
    setSrc($("v-b"), step.targetIsA ? it.clips.foil : it.clips.target);
    $("v-pick-a").checked = false; $("v-pick-b").checked = false; $("v-rating").value = "";
    $("v-answer").disabled = true; $("v-next").disabled = true;
    $("vcmrt").hidden = false;
    runVcmrt();
  }
  function runVcmrt() {
    playInTurn([$("v-ref"), $("v-a"), $("v-b")], $("v-status"), function () { played = true; $("v-answer").disabled = false; checkVcmrt(); });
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
  ["v-pick-a", "v-pick-b"].forEach(function (id) { $(id).addEventListener("change", checkVcmrt); });
  $("v-rating").addEventListener("input", checkVcmrt);
  $("v-replay").addEventListener("click", runVcmrt);
  $("v-next").addEventListener("click", function () {
    var step = steps[pos], it = step.item;
    var pickedA = $("v-pick-a").checked;
    var chosen = (pickedA === step.targetIsA) ? it.target : it.foil;
    answers.push({ viewer: viewer, test: "vcmrt", item: it.id, rate: it.rate, syllables: it.syllables,
      target: it.target, foil: it.foil, chosen: chosen, rating: ratingOf($("v-rating")), feature: "" });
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
    label.appendChild(document.createTextNode(S.features[code] + " "));
    label.appendChild(input); row.appendChild(label); $("d-features").appendChild(row);
    featureInputs[code] = input;
  });
  function showDam(step) {
    var it = step.item, n = steps.filter(function (s) { return s.kind === "dam"; }).length;
    var k = steps.slice(0, pos + 1).filter(function (s) { return s.kind === "dam"; }).length;
    $("d-progress").textContent = "(" + k + " of " + n + ")";
    $("d-ref-caption").textContent = it.reference_kind === "real" ? "Reference (real video)" :
      "Reference (synthesizer, reference profile)";
    setSrc($("d-ref"), it.reference);
    setSrc($("d-syn"), it.synthetic);
    Object.keys(featureInputs).forEach(function (c) { featureInputs[c].value = ""; });
    $("d-answer").disabled = true; $("d-next").disabled = true;
    $("dam").hidden = false;
    runDam();
  }
  function runDam() {
    playInTurn([$("d-ref"), $("d-syn")], $("d-status"), function () { played = true; $("d-answer").disabled = false; checkDam(); });
  }
  function checkDam() {
    var ok = played && Object.keys(featureInputs).every(function (c) { return ratingOf(featureInputs[c]) !== null; });
    $("d-next").disabled = !ok;
  }
  $("d-replay").addEventListener("click", runDam);
  $("d-next").addEventListener("click", function () {
    var it = steps[pos].item;
    Object.keys(featureInputs).forEach(function (code) {
      answers.push({ viewer: viewer, test: "dam", item: it.id, rate: it.rate, syllables: it.syllables,
        target: "", foil: "", chosen: "", rating: ratingOf(featureInputs[code]), feature: code });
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
    $("done").hidden = false;
    $("done-line").textContent = answers.length + " answers; viewer " + viewer + ", order seed " + seed +
      " (rows are in the order shown); file " + fileName();
  }
  $("download").addEventListener("click", function () {
    var blob = new Blob([toCsv(answers)], { type: "text/csv" });
    var a = document.createElement("a");
    a.href = URL.createObjectURL(blob); a.download = fileName();
    document.body.appendChild(a); a.click(); document.body.removeChild(a);
    saved = true;
  });
})();
