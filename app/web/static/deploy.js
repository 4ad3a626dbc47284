// Job page, "Deploy to arm": port picker, deploy, run/stop, live telemetry, deployment history.
// Talks only to this server's /jobs/{id}/deploy/... endpoints (app/web/deploy.py), which act with
// the server's token in development mode, or with the token typed on the page otherwise.
(function () {
  "use strict";
  var box = document.getElementById("deploy");
  if (!box) return;
  var $ = function (id) { return document.getElementById(id); };
  var base = "/jobs/" + encodeURIComponent(box.dataset.jobId) + "/deploy";
  var figure = parseFloat(box.dataset.figure);
  var askToken = box.dataset.askToken === "true";
  var portSel = $("deploy-port"), device = $("deploy-device"), baud = $("deploy-baud");
  var note = $("deploy-ports-note"), out = $("deploy-result"), runNote = $("run-note");
  var tokenEl = $("deploy-token");

  var headers = function (json) {
    var csrf = document.querySelector('meta[name="dlcc-csrf"]');
    var h = { Accept: "application/json", "X-DLCC-Page": "1", "X-DLCC-CSRF": csrf ? csrf.content : "" };
    if (json) h["Content-Type"] = "application/json";
    if (tokenEl && tokenEl.value) h["X-DLCC-Token"] = tokenEl.value;
    return h;
  };
  var call = function (method, path, body) {
    var opts = { method: method, headers: headers(!!body), cache: "no-store", credentials: "same-origin" };
    if (body) opts.body = JSON.stringify(body);
    return fetch(base + path, opts).then(function (r) {
      return r.json().catch(function () { return {}; }).then(function (data) { return { ok: r.ok, status: r.status, data: data }; });
    });
  };
  var WHY = {
    400: "Bad request", 401: "Not authorised", 403: "Port not allowed", 404: "No such job", 409: "Refused",
    422: "Invalid input", 502: "The device answered wrongly", 504: "No answer from the device",
  };
  var words = function (res) {  // an error answer in words
    var d = res.data && res.data.detail;
    var text = Array.isArray(d)
      ? d.map(function (e) { return (e.field ? e.field + ": " : "") + (e.reason || e.msg); }).join("; ")
      : String(d || "HTTP " + res.status);
    var kind = res.data && res.data.error_type ? " [" + res.data.error_type + "]" : "";
    return (WHY[res.status] || "Error") + " (" + res.status + "): " + text + kind;
  };
  var target = function () {
    return {
      port: portSel.value,
      device_id: parseInt(device.value, 10),
      baudrate: parseInt(baud.value, 10),
    };
  };
  var fmt = function (v, unit, digits) {
    if (v === null || v === undefined || !isFinite(v)) return "–";
    return Number(v).toPrecision(digits || 4).replace(/(\.\d*?)0+$/, "$1").replace(/\.$/, "") + (unit ? " " + unit : "");
  };
  var el = function (tag, text, cls) {
    var e = document.createElement(tag);
    if (text !== undefined && text !== null) e.textContent = text;
    if (cls) e.className = cls;
    return e;
  };

  // ------------------------------------------------------------------ ports
  var describe = function (p) {
    if (p.busy) return p.port + " — busy (another operation)";
    var a = p.answer;
    if (!a) return p.port + " — no answer";
    if (!a.is_gateway) return p.port + " — model " + a.model_number + " (not a DLCC gateway)";
    var bits = ["DLCC gateway"];
    if (a.dof) bits.push(a.dof + " joints");
    if (a.state) bits.push(a.state);
    return p.port + " — " + bits.join(", ");
  };
  var loadPorts = function () {
    if (askToken && !(tokenEl && tokenEl.value)) {
      note.textContent = "Enter the API token to look for gateways.";
      return Promise.resolve();
    }
    var keep = portSel.value;
    note.textContent = "Looking for gateways at id " + device.value + "…";
    var q = "?probe=true&device_id=" + encodeURIComponent(device.value) + "&baudrate=" + encodeURIComponent(baud.value);
    return call("GET", "/ports" + q).then(function (res) {
      if (!res.ok) { note.textContent = words(res); return; }
      var ports = res.data.ports || [];
      portSel.textContent = "";
      if (!ports.length) {
        portSel.appendChild(el("option", "no allowlisted port exists"));
        portSel.options[0].value = "";
        note.textContent = "No port on the allowlist exists on the server (" + (res.data.allowlist || []).join(", ") + ").";
        return;
      }
      var best = null, gateways = 0;
      ports.forEach(function (p) {
        var o = el("option", describe(p));
        o.value = p.port;
        o.dataset.gateway = p.answer && p.answer.is_gateway ? "true" : "false";
        portSel.appendChild(o);
        if (p.answer && p.answer.is_gateway) { gateways++; if (best === null) best = p.port; }
      });
      portSel.value = keep && ports.some(function (p) { return p.port === keep; }) ? keep : (best || ports[0].port);
      note.textContent = ports.length + " allowlisted port" + (ports.length === 1 ? "" : "s") + ", " +
        gateways + " with a DLCC gateway answering at id " + res.data.device_id + ".";
    }).catch(function (err) { note.textContent = "Could not list ports: " + err.message; });
  };
  $("deploy-refresh").addEventListener("click", loadPorts);
  device.addEventListener("change", loadPorts);
  if (tokenEl) tokenEl.addEventListener("change", loadPorts);

  // ------------------------------------------------------------------ history
  var history = function () {
    return call("GET", "/history").then(function (res) {
      if (!res.ok) return;
      var tbody = $("deploy-history").tBodies[0];
      tbody.textContent = "";
      var items = res.data.items || [];
      if (!items.length) {
        var tr = el("tr", null, "empty"), td = el("td", "Not deployed yet.", "hint");
        td.colSpan = 10; tr.appendChild(td); tbody.appendChild(tr);
      }
      items.forEach(function (d) {
        var tr = el("tr");
        tr.dataset.outcome = d.outcome;
        var code = function (t) { var td = el("td"); td.appendChild(el("code", t)); return td; };
        tr.appendChild(el("td", String(d.created_at).slice(0, 19).replace("T", " ")));
        tr.appendChild(code(d.port));
        tr.appendChild(el("td", String(d.device_id), "n"));
        var oc = el("td"); oc.appendChild(el("span", d.outcome, "badge outcome-" + d.outcome)); tr.appendChild(oc);
        tr.appendChild(d.crc32_hex ? code("0x" + d.crc32_hex) : el("td", "–"));
        ["bytes", "packets", "retries"].forEach(function (k) { tr.appendChild(el("td", d[k] === null ? "–" : String(d[k]), "n")); });
        tr.appendChild(el("td", fmt(d.duration_s, "", 3), "n"));
        var notes = el("td", null, "notes");
        if (d.forced) {
          notes.appendChild(el("strong", "forced"));
          notes.appendChild(document.createTextNode((d.reason ? ": " + d.reason : "") + (d.error ? "; " : "")));
        }
        if (d.error) notes.appendChild(document.createTextNode(d.error));
        tr.appendChild(notes);
        tbody.appendChild(tr);
      });
    }).catch(function () { /* the table keeps its last content */ });
  };

  // ------------------------------------------------------------------ deploy
  var form = $("deploy-form"), btn = $("deploy-btn"), force = $("deploy-force"), reason = $("deploy-reason");
  var show = function (ok, lines) {
    out.hidden = false;
    out.className = "deploy-result " + (ok ? "tone-ok" : "tone-bad");
    out.textContent = "";
    lines.forEach(function (l, i) { out.appendChild(el(i === 0 ? "strong" : "p", l)); });
  };
  form.addEventListener("submit", function (ev) {
    ev.preventDefault();
    var body = target();
    if (!body.port) { show(false, ["Pick a serial port first."]); return; }
    if (force) { body.force = force.checked; body.reason = reason.value; }
    if (force && force.checked && !reason.value.trim()) {
      show(false, ["A reason is required to force an unverified controller."]); reason.focus(); return;
    }
    btn.disabled = true; btn.textContent = "Deploying…";
    out.hidden = false; out.className = "deploy-result"; out.textContent = "Uploading to " + body.port + "…";
    call("POST", "", body).then(function (res) {
      if (res.ok) {
        var d = res.data;
        show(true, [
          (d.verified ? "verified" : "NOT verified") + (d.armed ? " and armed" : "") + " on " + d.port + " (id " + d.device_id + ")",
          "CRC-32 0x" + d.crc32_hex + " · " + d.bytes + " bytes in " + d.packets + " packets · " + d.retries +
            " retries · " + fmt(d.duration_s, "s", 3) + (d.forced ? " · forced (unverified controller)" : ""),
        ]);
        $("t-state").textContent = d.armed ? "armed" : "loaded";
      } else {
        show(false, ["Deploy failed", words(res)]);
      }
      return history().then(loadPorts);
    }).catch(function (err) { show(false, ["Deploy failed", "Could not reach the server: " + err.message]); })
      .then(function () { btn.disabled = false; btn.textContent = "Deploy"; });
  });

  // ------------------------------------------------------------------ run, stop, telemetry
  var polling = null;
  var renderTelemetry = function (t) {
    $("t-state").textContent = t.state + (t.flags && t.flags.length ? " (" + t.flags.join(", ") + ")" : "");
    $("t-time").textContent = (isFinite(t.time) ? Number(t.time).toFixed(3) + " s" : "–") + " · tick " + t.tick;
    $("t-worst").textContent = fmt(t.worst_tracking_error, "rad");
    var ratio = $("t-ratio");
    if (isFinite(figure) && figure > 0 && isFinite(t.worst_tracking_error)) {
      var pct = 100 * (t.worst_tracking_error - figure) / figure;
      ratio.textContent = (pct >= 0 ? "+" : "") + pct.toFixed(1) + " %";
      ratio.className = Math.abs(pct) <= 10 ? "ok" : (t.state === "running" ? "" : "bad");
    } else {
      ratio.textContent = "–";
    }
  };
  var poll = function (tgt) {
    call("GET", "/telemetry?port=" + encodeURIComponent(tgt.port) + "&device_id=" + tgt.device_id + "&baudrate=" + tgt.baudrate)
      .then(function (res) {
        if (!res.ok) { runNote.textContent = words(res); polling = null; return; }
        renderTelemetry(res.data);
        if (res.data.state === "running") {
          polling = setTimeout(function () { poll(tgt); }, 200);
        } else {
          polling = null;
          runNote.textContent = "Run " + res.data.state + " at t = " + fmt(res.data.time, "s", 4) + ".";
        }
      })
      .catch(function (err) { runNote.textContent = "Could not read telemetry: " + err.message; polling = null; });
  };
  $("run-btn").addEventListener("click", function () {
    var tgt = target();
    if (!tgt.port) { runNote.textContent = "Pick a serial port first."; return; }
    tgt.realtime = $("run-realtime").checked;
    runNote.textContent = "Starting…";
    call("POST", "/run", tgt).then(function (res) {
      if (!res.ok) { runNote.textContent = "Run refused: " + words(res); return; }
      runNote.textContent = "Running on " + tgt.port + "…";
      if (polling) clearTimeout(polling);
      poll(tgt);
    }).catch(function (err) { runNote.textContent = "Could not reach the server: " + err.message; });
  });
  $("stop-btn").addEventListener("click", function () {
    var tgt = target();
    if (!tgt.port) { runNote.textContent = "Pick a serial port first."; return; }
    call("POST", "/stop", tgt).then(function (res) {
      if (!res.ok) { runNote.textContent = "Stop failed: " + words(res); return; }
      runNote.textContent = "Stopped (" + res.data.state + ").";
      if (polling) { clearTimeout(polling); polling = null; }
      poll(tgt);
    }).catch(function (err) { runNote.textContent = "Could not reach the server: " + err.message; });
  });

  if (portSel.options.length && (portSel.options[0].textContent || "").indexOf("no ports") === 0) return;
  loadPorts();
})();
