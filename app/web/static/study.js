// Study page: live progress (polls GET /api/v1/studies/{id} every 2 s until the study ends),
// row statuses and figures, and the plot redrawn whenever more points have ended.
(function () {
  "use strict";
  var box = document.getElementById("study-progress");
  if (!box || box.dataset.terminal === "true") return;
  var url = box.dataset.api + "/studies/" + encodeURIComponent(box.dataset.studyId);
  var done = Number(box.dataset.done);
  var $ = function (id) { return document.getElementById(id); };
  var kg = function (v) { return v === null || v === undefined ? "–" : v.toFixed(3) + " kg"; };
  var rows = {};
  document.querySelectorAll("#study-table tbody tr").forEach(function (tr) { rows[tr.dataset.jobId] = tr; });
  var render = function (s) {
    $("s-status").textContent = s.status;
    var badge = document.querySelector("#s-badge .badge");
    if (badge) { badge.textContent = s.status; badge.className = "badge status-" + s.status; }
    $("s-done").textContent = String(s.done);
    $("s-bar").value = s.done;
    ["running", "succeeded", "infeasible", "failed"].forEach(function (k) {
      $("s-" + k).textContent = String(s.counts[k] || 0);
    });
    s.points.forEach(function (p) {
      var tr = rows[p.job_id];
      if (!tr) return;
      tr.querySelector(".st").textContent = p.status;
      tr.querySelector(".cap").textContent = kg(p.dlcc_kg);
      tr.querySelector(".bound").textContent = kg(p.open_loop_dlcc_kg);
      var binds = tr.querySelector(".binding");
      if (binds) binds.textContent = p.binding && p.binding.length ? p.binding.join("; ") : "–";
    });
    var img = $("study-plot");
    if (img && s.done !== done) {
      img.src = url + "/plot.png?done=" + s.done;
    }
    done = s.done;
  };
  var poll = function () {
    fetch(url, { headers: { Accept: "application/json" }, cache: "no-store" })
      .then(function (r) { if (!r.ok) throw new Error("HTTP " + r.status); return r.json(); })
      .then(function (s) {
        render(s);
        if (s.status === "finished" || s.status === "cancelled") {
          box.dataset.terminal = "true";
        } else {
          setTimeout(poll, 2000);
        }
      })
      .catch(function () { setTimeout(poll, 4000); });
  };
  poll();
})();
