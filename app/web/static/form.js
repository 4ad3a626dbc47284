// Submit form: show only the fields that apply (robot type, link count, trajectory type, payload
// mode, guided/JSON). Without JavaScript every field shows and the server ignores the unused ones.
(function () {
  "use strict";
  var form = document.getElementById("job-form");
  if (!form) return;
  var PRESET_JOINTS = 2;

  function val(name) {
    var el = form.elements[name];
    if (!el) return "";
    if (el instanceof RadioNodeList) return el.value;
    return el.value;
  }
  function show(el, on) { el.hidden = !on; }

  function update() {
    var mode = val("mode") || "guided";
    form.querySelectorAll("[data-mode]").forEach(function (el) { show(el, el.dataset.mode === mode); });
    var planar = val("robot_choice") === "planar";
    form.querySelectorAll("[data-robot]").forEach(function (el) { show(el, planar); });
    var spatial = val("robot_choice").indexOf("library:") === 0;
    form.querySelectorAll("[data-spatial]").forEach(function (el) {
      show(el, (el.dataset.spatial === "on") === spatial);
    });
    var n = planar ? parseInt(val("n_links") || "2", 10) : PRESET_JOINTS;
    form.querySelectorAll("[data-joint]").forEach(function (el) { show(el, parseInt(el.dataset.joint, 10) < n); });
    var traj = val("trajectory.type");
    form.querySelectorAll("[data-traj]").forEach(function (el) {
      show(el, el.dataset.traj.split(" ").indexOf(traj) >= 0);
    });
    var pay = val("payload.mode");
    form.querySelectorAll("[data-payload]").forEach(function (el) { show(el, el.dataset.payload === pay); });
  }

  form.addEventListener("change", update);
  update();
  var summary = document.getElementById("error-summary");
  if (summary) summary.scrollIntoView({ block: "start" });

  var compare = document.getElementById("compare-form");
  if (compare) {
    var btn = document.getElementById("compare-btn");
    var boxes = compare.querySelectorAll("input[name=ids]");
    var sync = function () {
      var n = 0;
      boxes.forEach(function (b) { if (b.checked) n++; });
      btn.disabled = n < 2;
    };
    compare.addEventListener("change", sync);
    compare.addEventListener("submit", function (ev) {  // one tidy URL: /compare?ids=a,b
      ev.preventDefault();
      var ids = [];
      boxes.forEach(function (b) { if (b.checked) ids.push(b.value); });
      window.location.href = "/compare?ids=" + ids.map(encodeURIComponent).join(",");
    });
    sync();
  }
})();
