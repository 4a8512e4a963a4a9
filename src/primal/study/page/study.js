// The perceptual-study page (docs/study.md). Reads the set's manifest from manifest.js (globals
// STUDY_MANIFEST / STUDY_CHECKSUM: fetch() of file:// is blocked), shows the pairs in
// a random order, records the choice and the response time (ms from showing the pair to the
// click), and offers the answers as a JSON download. No network access, no storage.
(function () {
  "use strict";
  var PAGE_VERSION = "1";
  var ANSWERS_FORMAT = "motion-study-answers/1";
  var manifest = window.STUDY_MANIFEST;
  var checksum = window.STUDY_CHECKSUM;
  var $ = function (id) { return document.getElementById(id); };

  function randomHex(bytes) {
    var a = new Uint8Array(bytes);
    window.crypto.getRandomValues(a);
    return Array.prototype.map.call(a, function (x) { return ("0" + x.toString(16)).slice(-2); }).join("");
  }

  function shuffled(items) {  // Fisher-Yates with crypto randomness
    var out = items.slice();
    for (var i = out.length - 1; i > 0; i--) {
      var r = new Uint32Array(1);
      window.crypto.getRandomValues(r);
      var j = r[0] % (i + 1);
      var t = out[i]; out[i] = out[j]; out[j] = t;
    }
    return out;
  }

  if (!manifest || !checksum || !Array.isArray(manifest.pairs) || manifest.pairs.length === 0) {
    var err = $("load-error");
    err.textContent = "This study could not be loaded: manifest.js is missing or empty.";
    err.hidden = false;
    return;
  }

  var state = { participant: "", order: shuffled(manifest.pairs), index: -1, shownAt: 0, answers: [],
                startedAt: null, finishedAt: null, ready: false };
  $("pair-count").textContent = String(manifest.pairs.length);
  $("question").textContent = manifest.question || "Which motion looks more natural?";
  $("participant").value = "p-" + randomHex(4);
  $("start").disabled = false;

  var video = $("video");
  function setChoices(enabled) {
    state.ready = enabled;
    $("choose-A").disabled = !enabled;
    $("choose-B").disabled = !enabled;
  }
  video.addEventListener("loadeddata", function () { setChoices(true); });
  video.addEventListener("error", function () {
    $("progress-text").textContent = "This video cannot be played in this browser (H.264 MP4 needed).";
  });

  function show(i) {
    state.index = i;
    var pair = state.order[i];
    var n = state.order.length;
    $("progress-text").textContent = "Pair " + (i + 1) + " of " + n;
    $("progress-bar").style.width = (100 * i / n) + "%";
    setChoices(false);
    video.src = pair.video;
    video.load();
    var p = video.play();
    if (p && p.catch) { p.catch(function () { /* autoplay refused: the participant presses Replay */ }); }
    state.shownAt = performance.now();
  }

  function choose(choice) {
    if (!state.ready) { return; }
    var pair = state.order[state.index];
    state.answers.push({ pair: pair.id, choice: choice, position: state.index,
                         response_ms: Math.round(performance.now() - state.shownAt) });
    if (state.index + 1 < state.order.length) {
      show(state.index + 1);
    } else {
      finish();
    }
  }

  function finish() {
    state.finishedAt = new Date().toISOString();
    video.pause();
    video.removeAttribute("src");
    $("progress-bar").style.width = "100%";
    $("trial").hidden = true;
    $("answered").textContent = String(state.answers.length);
    $("done").hidden = false;
  }

  function answersJson() {
    return JSON.stringify({ format: ANSWERS_FORMAT, page_version: PAGE_VERSION, participant: state.participant,
                            manifest_sha256: checksum, protocol: manifest.protocol, started_at: state.startedAt,
                            finished_at: state.finishedAt, answers: state.answers }, null, 2);
  }

  $("start").addEventListener("click", function () {
    var id = $("participant").value.trim();
    if (!id) { $("participant").focus(); return; }
    state.participant = id;
    state.startedAt = new Date().toISOString();
    $("intro").hidden = true;
    $("trial").hidden = false;
    show(0);
  });
  $("choose-A").addEventListener("click", function () { choose("A"); });
  $("choose-B").addEventListener("click", function () { choose("B"); });
  $("replay").addEventListener("click", function () { video.currentTime = 0; video.play(); });
  document.addEventListener("keydown", function (e) {
    if ($("trial").hidden) { return; }
    if (e.key === "a" || e.key === "A") { choose("A"); }
    if (e.key === "b" || e.key === "B") { choose("B"); }
  });
  $("download").addEventListener("click", function () {
    var blob = new Blob([answersJson()], { type: "application/json" });
    var a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "answers-" + manifest.protocol + "-" + state.participant.replace(/[^A-Za-z0-9_-]/g, "_") + ".json";
    document.body.appendChild(a);
    a.click();
    setTimeout(function () { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
  });
}());
