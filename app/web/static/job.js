// Job page: live progress (polls GET /api/v1/jobs/{id}, no reload until the job ends) and the
// arm animation (canvas driven by the result's series, fetched from /jobs/{id}/animation.json:
// play, pause, time slider, speed).
(function () {
  "use strict";

  // ------------------------------------------------------------------ progress
  var box = document.getElementById("progress");
  var TERMINAL = ["succeeded", "infeasible", "failed", "cancelled"];
  if (box && box.dataset.terminal !== "true") {
    var url = box.dataset.api + "/jobs/" + encodeURIComponent(box.dataset.jobId);
    var last = null, lastAt = Date.now(), seen = [];
    var $ = function (id) { return document.getElementById(id); };
    var fmt = function (s) {
      if (!isFinite(s) || s < 0) return "–";
      return s < 60 ? s.toFixed(1) + " s" : Math.floor(s / 60) + " min " + Math.round(s % 60) + " s";
    };
    var elapsed = function () {
      if (!last) return;
      var since = (Date.now() - lastAt) / 1000;
      var t0 = last.started_at || last.created_at;
      var ref = last.heartbeat_at && last.heartbeat_at > last.updated_at ? last.heartbeat_at : last.updated_at;
      var s = (Date.parse(ref) - Date.parse(t0)) / 1000 + since;
      $("p-elapsed").textContent = (last.status === "queued" ? "queued " : "") + fmt(s);
    };
    var render = function (job) {
      last = job; lastAt = Date.now();
      $("p-status").textContent = job.status;
      var badge = $("job-badge");  // the heading's badge says what the progress box says
      if (badge) { badge.textContent = job.status; badge.className = "badge status-" + job.status; }
      $("p-stage").textContent = job.stage || "–";
      $("p-iteration").textContent = String(job.iteration);
      $("p-attempts").textContent = String(job.attempts);
      $("p-percent").textContent = (100 * job.progress).toFixed(1) + " %";
      $("progress-bar").value = job.progress;
      $("p-message").textContent = job.message || "";
      if (seen[seen.length - 1] !== job.stage) {
        seen.push(job.stage);
        $("p-log").textContent = "stages: " + seen.join(" → ");
      }
      box.dataset.status = job.status;
      elapsed();
    };
    var poll = function () {
      fetch(url, { headers: { Accept: "application/json" }, cache: "no-store" })
        .then(function (r) { if (!r.ok) throw new Error("HTTP " + r.status); return r.json(); })
        .then(function (job) {
          render(job);
          if (TERMINAL.indexOf(job.status) >= 0) {
            box.dataset.terminal = "true";
            $("p-message").textContent = "Finished (" + job.status + "): loading the results…";
            setTimeout(function () { window.location.reload(); }, 300);
          } else {
            setTimeout(poll, 500);
          }
        })
        .catch(function (err) {
          $("p-message").textContent = "Could not reach the server (" + err.message + "); retrying…";
          setTimeout(poll, 2000);
        });
    };
    setInterval(elapsed, 250);
    poll();
  }

  // ------------------------------------------------------------------ animation
  var dataEl = document.getElementById("anim-data");
  var canvas = document.getElementById("arm-canvas");
  if (!dataEl || !canvas) return;
  // the series is fetched on its own (the page itself never carries it)
  fetch(dataEl.dataset.src, { credentials: "same-origin", headers: { Accept: "application/json" } })
    .then(function (r) { if (!r.ok) throw new Error("HTTP " + r.status); return r.json(); })
    .then(animate)
    .catch(function (err) {
      var t = document.getElementById("anim-time");
      if (t) t.textContent = "animation unavailable (" + err.message + ")";
    });

  function animate(d) {
  var ctx = canvas.getContext("2d");
  var slider = document.getElementById("anim-slider");
  var out = document.getElementById("anim-time");
  var play = document.getElementById("anim-play");
  var speed = document.getElementById("anim-speed");
  var N = d.time.length, T0 = d.time[0], T1 = d.time[N - 1];
  var reach = d.lengths.reduce(function (a, b) { return a + b; }, 0);

  var xs = [0, -0.2 * reach, 0.2 * reach], ys = [0, -0.2 * reach, 0.2 * reach];
  [d.tool_xy, d.tool_xy_d].forEach(function (p) { (p || []).forEach(function (v) { xs.push(v[0]); ys.push(v[1]); }); });
  var joints = function (q) {
    var pts = [[0, 0]], phi = 0;
    for (var k = 0; k < d.lengths.length; k++) {
      phi += q[k];
      var p = pts[pts.length - 1];
      pts.push([p[0] + d.lengths[k] * Math.cos(phi), p[1] + d.lengths[k] * Math.sin(phi)]);
    }
    return pts;
  };
  d.q.forEach(function (q) { joints(q).forEach(function (p) { xs.push(p[0]); ys.push(p[1]); }); });
  var minX = Math.min.apply(null, xs), maxX = Math.max.apply(null, xs);
  var minY = Math.min.apply(null, ys), maxY = Math.max.apply(null, ys);
  var pad = 30, W = canvas.width, H = canvas.height;
  var scale = Math.min((W - 2 * pad) / (maxX - minX || 1), (H - 2 * pad) / (maxY - minY || 1));
  var ox = pad + ((W - 2 * pad) - scale * (maxX - minX)) / 2 - scale * minX;
  var oy = H - pad - ((H - 2 * pad) - scale * (maxY - minY)) / 2 + scale * minY;
  var X = function (x) { return ox + scale * x; }, Y = function (y) { return oy - scale * y; };

  var line = function (pts, upto, color, width, dash) {
    if (!pts || !pts.length) return;
    ctx.beginPath(); ctx.setLineDash(dash || []); ctx.strokeStyle = color; ctx.lineWidth = width;
    for (var i = 0; i <= Math.min(upto, pts.length - 1); i++) {
      var p = pts[i];
      if (i === 0) ctx.moveTo(X(p[0]), Y(p[1])); else ctx.lineTo(X(p[0]), Y(p[1]));
    }
    ctx.stroke(); ctx.setLineDash([]);
  };
  var draw = function (i) {
    ctx.clearRect(0, 0, W, H);
    ctx.strokeStyle = "#e6e9ed"; ctx.lineWidth = 1;  // ground line through the base
    ctx.beginPath(); ctx.moveTo(0, Y(0)); ctx.lineTo(W, Y(0)); ctx.stroke();
    line(d.tool_xy_d, N, "#e07b00", 2, [8, 6]);
    line(d.tool_xy, i, "#1f77b4", 2.5);
    var pts = joints(d.q[i]);
    ctx.strokeStyle = "#333"; ctx.lineWidth = 6; ctx.lineCap = "round";
    ctx.beginPath(); ctx.moveTo(X(0), Y(0));
    pts.slice(1).forEach(function (p) { ctx.lineTo(X(p[0]), Y(p[1])); }); ctx.stroke();
    pts.forEach(function (p, k) {
      ctx.fillStyle = k === pts.length - 1 ? "#d62728" : "#fff";
      ctx.strokeStyle = "#333"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(X(p[0]), Y(p[1]), k === 0 ? 8 : 5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    });
    ctx.fillStyle = "#333"; ctx.font = "14px sans-serif";
    ctx.fillText("t = " + d.time[i].toFixed(3) + " s", 10, 20);
    ctx.fillStyle = "#e07b00"; ctx.fillText("- - desired path", 10, 40);
    ctx.fillStyle = "#1f77b4"; ctx.fillText("—— simulated", 10, 58);
    out.textContent = d.time[i].toFixed(3) + " s";
    slider.value = String(i);
  };
  var index = function (t) {  // last sample at or before t
    var lo = 0, hi = N - 1;
    while (lo < hi) { var m = (lo + hi + 1) >> 1; if (d.time[m] <= t) lo = m; else hi = m - 1; }
    return lo;
  };
  var running = false, tNow = T0, wall = 0;
  var step = function (ts) {
    if (!running) return;
    if (wall) tNow += (ts - wall) / 1000 * parseFloat(speed.value);
    wall = ts;
    if (tNow >= T1) { tNow = T1; draw(N - 1); stop(); return; }
    draw(index(tNow));
    requestAnimationFrame(step);
  };
  var start = function () {
    if (tNow >= T1) tNow = T0;
    running = true; wall = 0; play.textContent = "Pause"; play.setAttribute("aria-pressed", "true");
    requestAnimationFrame(step);
  };
  var stop = function () { running = false; play.textContent = "Play"; play.setAttribute("aria-pressed", "false"); };
  play.addEventListener("click", function () { if (running) stop(); else start(); });
  slider.addEventListener("input", function () {
    stop(); var i = parseInt(slider.value, 10); tNow = d.time[i]; draw(i);
  });
  slider.max = String(N - 1);
  play.disabled = false;
  draw(0);
  }
})();
