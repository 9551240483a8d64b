// hapticlab view: the page of a live run or a recording (docs/view.md).
//
// The server sends a "scene" once, a "history" of the last window, then a "frame" per
// graphics tick (each with STATE and one scope POINT: the newest value and the min and
// max of every row since the previous frame). This script keeps the newest frame and
// draws it once per animation frame: the scene canvas, the readouts, the health, and
// the four uPlot scopes. Nulls (NaN or infinite values, or not measured) show as "—".
"use strict";

(function () {
  const DASH = "\u2014";
  const COLORS = {
    position_m: "#4fc3f7", force_N: "#ffb74d", environment_force_N: "#ce93d8",
    motor_force_N: "#ff7043", force_asked_N: "#ce93d8", current_A: "#81c784", duty: "#f48fb1", duty_controller: "#90a4ae",
  };
  const LIMIT_SHORT = { pwm: "PWM duty at \u00b11", force_limit: "force-limit clip",
    current_limit: "current limit" };
  const $ = (id) => document.getElementById(id);

  let ws = null;
  let scene = null;
  let state = null;
  let fresh = false;          // a frame arrived since the last draw
  let frameCount = 0;
  let ended = false;
  let scopesPaused = false;
  let nextId = 1;
  const pending = new Map(); // reply id -> what was asked, for the message line
  let pendingHand = undefined; // a drag's target waiting for the next animation frame
  let dragging = false;
  let forceRef = 1;           // N: the force arrow's full length (only grows, per scene)
  let scopes = [];            // {def, plot, data, columns}
  // counters for a person (or a test) diagnosing a slow page, from the console
  const stats = { received: 0, drawn: 0, drawMs: 0 };
  window.hapticlabView = stats;
  // each time scope's shown time range [min, max] (s), by id
  stats.scopeRanges = () => Object.fromEntries(scopes.map((s) => [s.def.id,
    [s.plot.scales.x.min, s.plot.scales.x.max]]));

  // -- numbers ---------------------------------------------------------------------
  function isNum(v) { return typeof v === "number" && Number.isFinite(v); }
  function fmt(v, digits) {
    if (!isNum(v)) return DASH;
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(digits === undefined ? 2 : digits);
    return v.toFixed(digits === undefined ? 3 : digits);
  }
  function fmtSig(v) {  // four significant digits, for gains and stiffnesses
    if (!isNum(v)) return DASH;
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e4 || a < 1e-2)) return v.toExponential(2);
    return String(Number(v.toPrecision(4)));
  }
  function withUnit(v, digits, unit) { return isNum(v) ? fmt(v, digits) + " " + unit : DASH; }
  // A DOM text change costs the renderer a style, layout and paint pass: write only what
  // changed (the last text written is kept on the element, so nothing is read back)
  function setText(el, text) {
    if (el.hapticlabText === text) return;
    el.hapticlabText = text;
    el.textContent = text;
  }
  function setData(el, text) {
    if (el.hapticlabData === text) return;
    el.hapticlabData = text;
    el.dataset.value = text;
  }
  function setValue(id, raw, text) {
    const el = $(id);
    setData(el, isNum(raw) ? String(raw) : "");
    setText(el, text);
  }

  // -- messages --------------------------------------------------------------------
  function showMessage(text, kind) {
    const el = $("message");
    el.textContent = text || "";
    el.className = "message" + (text ? " " + (kind || "notice") : "");
  }
  function send(msg, what) {
    if (!ws || ws.readyState !== WebSocket.OPEN) {
      if (msg.type === "estop") {  // the one message that must get through: by HTTP then
        fetch("/control", { method: "POST", body: JSON.stringify(msg) })
          .then((r) => r.json()).then((r) => showMessage(r.ok ? "emergency stop sent over "
            + "HTTP (the stream is down)" : "emergency stop: " + r.error, r.ok ? "notice" : "error"))
          .catch(() => showMessage("not connected: the emergency stop was NOT sent", "error"));
        return;
      }
      showMessage("not connected: " + (what || msg.type) + " was not sent", "error");
      return;
    }
    msg.id = nextId++;
    pending.set(msg.id, what || msg.type);
    ws.send(JSON.stringify(msg));
  }
  function onReply(r) {
    const what = pending.get(r.id);
    pending.delete(r.id);
    if (!r.ok) {
      showMessage((what ? what + ": " : "") + r.error, "error");
      // a refused value is not the loop's: show the requested one again at the next frame
      for (const e of tunableRows) { e.shown = null; e.active = false; e.awaiting = undefined; }
    }
    else if ($("message").classList.contains("error") && what !== "hand") showMessage("");
  }

  // -- connection ------------------------------------------------------------------
  function setStatus(text, cls) {
    const el = $("status");
    el.textContent = text;
    el.className = "status " + cls;
  }
  function connect() {
    const proto = location.protocol === "https:" ? "wss://" : "ws://";
    ws = new WebSocket(proto + location.host + "/ws");
    ws.onopen = () => { if (!ended) setStatus("connected", "connected"); };
    ws.onclose = () => {
      ws = null;
      if (ended) return;
      setStatus("disconnected", "disconnected");
      setTimeout(connect, 1000);
    };
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      switch (msg.type) {
        case "scene": onScene(msg); break;
        case "history": onHistory(msg); break;
        case "frame": onFrame(msg); break;
        case "reply": onReply(msg); break;
        case "ended": onEnded(msg); break;
        default: break;
      }
    };
  }
  function onEnded(msg) {
    ended = true;
    setStatus("run ended", "ended");
    const s = msg.summary || {};
    const j = s.jitter_us || {};
    const faults = (s.faults || []).map((f) => f.cause + " at " + fmt(f.time_s, 3) + " s");
    showMessage("run ended: " + (isNum(s.ticks) ? s.ticks : DASH) + " ticks; jitter p99.9 "
      + fmt(j.p999, 0) + " \u00b5s; faults: " + (faults.length ? faults.join("; ") : "none"),
      faults.length ? "error" : "notice");
    for (const el of document.querySelectorAll("#controls button, #controls input, #hand-release"))
      el.disabled = true;
  }

  // -- scene set-up ----------------------------------------------------------------
  function onScene(sc) {
    scene = sc;
    forceRef = 1;
    const recording = sc.mode === "recording";
    $("mode").textContent = recording ? "recording" : "live";
    $("scene-info").textContent = [sc.architecture, sc.device_url,
      isNum(sc.rate_hz) ? sc.rate_hz + " Hz" : null].filter(Boolean).join(" \u00b7 ");
    $("scope-window").textContent = String(sc.scope_window_s);
    $("controls").hidden = recording;
    $("recording-bar").hidden = !recording;
    if (recording) setupTimeline(sc);
    const canvas = $("scene");
    canvas.classList.toggle("locked", !sc.hand_draggable);
    $("hand-release").disabled = !sc.hand_draggable;
    $("drag-hint").textContent = sc.hand_draggable
      ? "drag in the scene to move the hand's target"
      : (sc.hand_not_draggable_why || "the hand cannot be dragged here");
    buildTunables(sc.tunables || []);
    buildScopes(sc);
    buildXYLegend();
    xy = { t: [], x: [], f: XY.map(() => []) };
    xyDirty = true;
    if (sc.force_convention) setText($("force-convention"), "forces: " + sc.force_convention);
    if (sc.scope_span_s) setText($("scope-span"), "all of the recording, "
      + fmt(sc.scope_span_s[0], 3) + " to " + fmt(sc.scope_span_s[1], 3) + " s, the playhead white");
    if (sc.warnings && sc.warnings.length) showMessage(sc.warnings.join(" "), "notice");
  }

  // -- tunables --------------------------------------------------------------------
  const SLIDER_STEPS = 1000;
  function toFrac(t, v) {
    if (!isNum(v)) return 0;
    if (t.scale === "log") {
      const lo = Math.log10(t.lower), hi = Math.log10(t.upper);
      return (Math.log10(Math.max(v, t.lower)) - lo) / (hi - lo);
    }
    return (v - t.lower) / (t.upper - t.lower);
  }
  function fromFrac(t, f) {
    if (f <= 0) return t.lower;
    if (f >= 1) return t.upper;
    if (t.scale === "log") {
      const lo = Math.log10(t.lower), hi = Math.log10(t.upper);
      return Number(Math.pow(10, lo + f * (hi - lo)).toPrecision(4));
    }
    return Number((t.lower + f * (t.upper - t.lower)).toPrecision(6));
  }
  let tunableRows = [];
  const AWAIT_MS = 1000;
  // The slider's range: the declared one, cut at the stability bound where the run gives
  // one (contract C4: "bound_lower"/"bound_upper", null or absent where unbounded)
  function sliderRange(d) {
    const t = Object.assign({}, d);
    if (isNum(d.bound_lower) && d.bound_lower > t.lower) t.lower = d.bound_lower;
    if (isNum(d.bound_upper) && d.bound_upper < t.upper) t.upper = d.bound_upper;
    return t;
  }
  function boundText(d) {
    const parts = [];
    if (isNum(d.bound_lower)) parts.push("from " + fmtSig(d.bound_lower));
    if (isNum(d.bound_upper)) parts.push("up to " + fmtSig(d.bound_upper));
    if (!parts.length) return "";
    return "stable " + parts.join(" ") + " " + d.unit
      + (d.bound_method ? " (" + d.bound_method + ")" : "");
  }
  function buildTunables(list) {
    const box = $("tunables");
    box.textContent = "";
    tunableRows = [];
    for (const declared of list) {
      const t = sliderRange(declared);
      const bounded = isNum(declared.bound_lower) || isNum(declared.bound_upper);
      const row = document.createElement("div");
      row.className = "tunable-row";
      const name = document.createElement("div");
      name.className = "name";
      const label = document.createElement("span");
      label.textContent = t.label + " ";
      const unit = document.createElement("span");
      unit.className = "unit";
      unit.textContent = "(" + t.unit + ")";
      label.appendChild(unit);
      const now = document.createElement("span");
      now.className = "now";
      name.append(label, now);
      const inputs = document.createElement("div");
      inputs.className = "inputs";
      const range = document.createElement("input");
      range.type = "range";
      range.className = "tunable";
      range.min = "0"; range.max = String(SLIDER_STEPS); range.step = "1";
      range.dataset.target = t.target;
      range.setAttribute("aria-label", t.label + " (" + t.unit + ")");
      const num = document.createElement("input");
      num.type = "number";
      num.dataset.numberFor = t.target;
      num.min = String(t.lower); num.max = String(t.upper); num.step = "any";
      num.setAttribute("aria-label", t.label + " (" + t.unit + "), exact");
      const bounds = document.createElement("div");
      bounds.className = "bounds";
      bounds.textContent = fmtSig(declared.lower) + " to " + fmtSig(declared.upper) + " "
        + t.unit + " declared" + (t.scale === "log" ? ", log scale" : "");
      if (bounded) {
        // the slider ends at the bound: a mark where it lies, the method in its tooltip
        const why = boundText(declared) + "; beyond it the loop with this device is "
          + "unstable, and a request there is refused";
        // a mark at each end the bound cuts (or already cut: LiveRun may clip the range)
        const mark = () => {
          const m = document.createElement("span");
          m.className = "bound-mark";
          m.dataset.boundFor = t.target;
          m.title = why;
          return m;
        };
        if (isNum(declared.bound_lower)) inputs.append(mark());
        inputs.append(range);
        if (isNum(declared.bound_upper)) inputs.append(mark());
        inputs.append(num);
        range.title = why;
        const b = document.createElement("span");
        b.className = "bound";
        b.dataset.boundFor = t.target;
        b.title = why;
        b.textContent = "; " + boundText(declared);
        bounds.appendChild(b);
      } else inputs.append(range, num);
      row.append(name, inputs, bounds);
      box.appendChild(row);
      // awaiting: the value sent last, until the state's params show it (or a second has
      // passed): till then an older requested value from a frame on its way must not move
      // the slider back under a person's hand (or keyboard)
      const entry = { t, range, num, now, active: false, lastSent: 0, timer: null, shown: null,
        awaiting: undefined };
      tunableRows.push(entry);
      setTunable(entry, t.value);

      const sendValue = (value) => {
        entry.lastSent = performance.now();
        entry.awaiting = value;
        send({ type: "set", target: t.target, value }, t.label);
      };
      range.addEventListener("pointerdown", () => { entry.active = true; });
      // a click on the thumb fires no change: let go anywhere ends the drag all the same
      // (after this event's task: the range's own change, which sends, comes first)
      const release = () => setTimeout(() => {
        if (document.activeElement !== num) entry.active = false;
      }, 0);
      window.addEventListener("pointerup", release);
      window.addEventListener("pointercancel", release);
      range.addEventListener("input", () => {
        entry.active = true;
        const value = fromFrac(t, Number(range.value) / SLIDER_STEPS);
        num.value = String(value);
        // while dragging: at most 10 changes a second reach the loop
        clearTimeout(entry.timer);
        const wait = 100 - (performance.now() - entry.lastSent);
        if (wait <= 0) sendValue(value);
        else entry.timer = setTimeout(() => sendValue(value), wait);
      });
      range.addEventListener("change", () => {
        clearTimeout(entry.timer);
        sendValue(fromFrac(t, Number(range.value) / SLIDER_STEPS));
        entry.active = false;
      });
      num.addEventListener("focus", () => { entry.active = true; });
      num.addEventListener("blur", () => { entry.active = false; });
      num.addEventListener("change", () => {
        const value = Number(num.value);
        if (num.value.trim() === "" || !Number.isFinite(value)) {
          showMessage(t.label + ": " + JSON.stringify(num.value) + " is not a number", "error");
          return;
        }
        range.value = String(Math.round(toFrac(t, value) * SLIDER_STEPS));
        sendValue(value);  // exactly what was typed; the server checks the bounds
      });
    }
  }
  function setTunable(entry, value) {
    if (!isNum(value) || entry.shown === value) return;
    entry.shown = value;
    entry.range.value = String(Math.round(toFrac(entry.t, value) * SLIDER_STEPS));
    entry.num.value = String(value);
  }
  function renderedValue(target) {
    // environment.N.stiffness / .damping: the value the loop renders now (it ramps)
    const m = /^environment\.(\d+)\.(stiffness|damping|position)$/.exec(target);
    if (!m || !state || !state.environment) return undefined;
    const obj = state.environment[Number(m[1])];
    if (!obj) return undefined;
    return { stiffness: obj.stiffness_N_per_m, damping: obj.damping_N_s_per_m,
      position: obj.position_m }[m[2]];
  }
  function updateTunables() {
    for (const e of tunableRows) {
      const requested = state.params ? state.params[e.t.target] : undefined;
      if (e.awaiting !== undefined
          && (requested === e.awaiting || performance.now() - e.lastSent > AWAIT_MS))
        e.awaiting = undefined;
      if (!e.active && e.awaiting === undefined) setTunable(e, requested);
      const rendered = renderedValue(e.t.target);
      setText(e.now, rendered === undefined ? "set " + fmtSig(requested)
        : "now " + fmtSig(rendered));
      setData(e.now, isNum(rendered) ? String(rendered) : "");
    }
  }

  // -- scopes ----------------------------------------------------------------------
  function buildScopes(sc) {
    for (const s of scopes) s.plot.destroy();
    scopes = [];
    const channels = sc.channels;
    for (const def of sc.scopes) {
      const el = $("scope-" + def.id);
      el.textContent = "";
      const series = [{ label: "time (s)", value: (u, v) => fmt(v, 3) }];
      const bands = [];
      const columns = [];
      for (const ch of def.channels) {
        const color = COLORS[ch.column] || "#ddd";
        const base = series.length;
        const unit = def.unit === "1" ? "" : " " + def.unit;
        series.push({ label: ch.label, stroke: color, width: 1.5,
          value: (u, v) => (isNum(v) ? fmt(v, 3) + unit : DASH) });
        series.push({ label: ch.label + " min", stroke: "transparent", width: 0,
          class: "band", points: { show: false } });
        series.push({ label: ch.label + " max", stroke: "transparent", width: 0,
          class: "band", points: { show: false } });
        bands.push({ series: [base + 2, base + 1], fill: color + "4d" });
        columns.push({ index: channels.indexOf(ch.column), scale: ch.scale || 1 });
      }
      const data = series.map(() => []);
      const width = Math.max(300, el.clientWidth - 8);
      const yLabel = def.unit === "1" ? "duty (1)" : def.unit;  // the title says the rest
      // a live run: the last window, scrolling; a recording: all of it (its data from the
      // first row), the playhead marked
      const span = sc.scope_span_s;
      const xRange = span ? () => [span[0], span[1] > span[0] ? span[1] : span[0] + 1e-3]
        : (u, min, max) => [max - sc.scope_window_s, max];
      const plot = new uPlot({
        title: def.title + " (" + def.unit + ")",
        width, height: 190,
        series, bands,
        cursor: { drag: { x: false, y: false } },
        legend: { live: true },
        hooks: { draw: [drawMarks] },
        scales: { x: { time: false, range: xRange } },
        axes: [
          { label: "time (s)", stroke: "#8693a4", grid: { stroke: "#1f2833" },
            ticks: { stroke: "#26313e" }, labelSize: 18, size: 36 },
          { label: yLabel, stroke: "#8693a4", grid: { stroke: "#1f2833" },
            ticks: { stroke: "#26313e" }, labelSize: 18, size: 58 },
        ],
      }, data, el);
      // the min and max series draw only as the band: keep them out of the legend
      plot.root.querySelectorAll(".u-legend .u-series").forEach((tr, i) => {
        if (i > 0 && (i - 1) % 3 !== 0) tr.classList.add("band");
      });
      scopes.push({ def, plot, data, columns, dirty: true });
    }
  }
  // the scene changes and faults (dashed: blue, red) and a recording's playhead (white),
  // drawn over each time scope
  function drawMarks(u) {
    const c = u.ctx, top = u.bbox.top, bottom = u.bbox.top + u.bbox.height;
    const [x0, x1] = [u.scales.x.min, u.scales.x.max];
    c.save();
    c.lineWidth = 1.5 * (window.devicePixelRatio || 1);
    c.font = Math.round(10 * (window.devicePixelRatio || 1)) + "px system-ui, sans-serif";
    for (const m of (state && state.markers) || []) {
      if (!isNum(m.time_s) || m.time_s < x0 || m.time_s > x1) continue;
      const x = u.valToPos(m.time_s, "x", true);
      c.strokeStyle = m.kind === "fault" ? "#ef5350" : (m.kind === "scene" ? "#4fc3f7" : "#8693a4");
      c.setLineDash([5, 4]);
      c.beginPath(); c.moveTo(x, top); c.lineTo(x, bottom); c.stroke();
      c.setLineDash([]);
      c.fillStyle = c.strokeStyle;
      c.fillText(m.kind === "scene" ? "\u0394" : (m.kind === "fault" ? "!" : "\u00b7"), x + 3, top + 12);
    }
    if (scene && scene.scope_span_s && state && isNum(state.time_s)) {
      const x = u.valToPos(state.time_s, "x", true);
      c.strokeStyle = "#eceff1";
      c.beginPath(); c.moveTo(x, top); c.lineTo(x, bottom); c.stroke();
    }
    c.restore();
  }
  function pushPoint(p) {
    pushXY(p);
    for (const s of scopes) {
      const d = s.data;
      const n = d[0].length;
      if (n && p.time_s < d[0][n - 1]) for (const a of d) a.length = 0; // time went back
      d[0].push(p.time_s);
      s.columns.forEach((c, j) => {
        const scale = (v) => (isNum(v) ? v * c.scale : null);
        d[1 + 3 * j].push(scale(p.last[c.index]));
        d[2 + 3 * j].push(scale(p.min[c.index]));
        d[3 + 3 * j].push(scale(p.max[c.index]));
      });
      const keepFrom = scene.scope_span_s ? -Infinity : p.time_s - scene.scope_window_s;
      let drop = 0;
      while (drop < d[0].length && d[0][drop] < keepFrom) drop++;
      if (drop) for (const a of d) a.splice(0, drop);
      s.dirty = true;
    }
  }
  function drawScopes() {
    if (scopesPaused) return;
    for (const s of scopes) {
      if (!s.dirty) continue;
      s.plot.setData(s.data);
      s.dirty = false;
    }
    if (xyDirty) drawXY();
  }

  // -- force against position ------------------------------------------------------
  // One dot per scope point: the newest row's position and forces (a true sample pair;
  // the band's min and max do not pair up), over the scopes' window (a recording: up to
  // the playhead). The stall force (the most the motor makes at rest) dashed.
  const XY = [
    { column: "force_N", label: "sensed (hand on TCP)" },
    { column: "motor_force_N", label: "applied (motor on TCP)" },
    { column: "force_asked_N", label: "asked" },
  ];
  let xy = { t: [], x: [], f: XY.map(() => []) }, xyDirty = false;
  const xyCanvas = $("xy"), xyCtx = xyCanvas.getContext("2d");
  function pushXY(p) {
    if (!scene) return;
    const ix = scene.channels.indexOf("position_m");
    xy.t.push(p.time_s);
    xy.x.push(ix >= 0 ? p.last[ix] : null);
    XY.forEach((d, j) => {
      const i = scene.channels.indexOf(d.column);
      xy.f[j].push(i >= 0 ? p.last[i] : null);
    });
    if (!scene.scope_span_s) {
      const keepFrom = p.time_s - scene.scope_window_s;
      let drop = 0;
      while (drop < xy.t.length && xy.t[drop] < keepFrom) drop++;
      if (drop) { xy.t.splice(0, drop); xy.x.splice(0, drop); for (const a of xy.f) a.splice(0, drop); }
    }
    xyDirty = true;
  }
  function buildXYLegend() {
    const box = $("xy-legend");
    box.textContent = "";
    for (const d of XY) {
      const sp = document.createElement("span");
      sp.style.color = COLORS[d.column];
      sp.textContent = "\u25cf " + d.label;
      box.appendChild(sp);
    }
    const sp = document.createElement("span");
    sp.textContent = "- - max at rest";
    box.appendChild(sp);
  }
  function drawXY() {
    xyDirty = false;
    const dpr = window.devicePixelRatio || 1;
    const w = xyCanvas.clientWidth, h = xyCanvas.clientHeight;
    if (xyCanvas.width !== Math.round(w * dpr) || xyCanvas.height !== Math.round(h * dpr)) {
      xyCanvas.width = Math.round(w * dpr); xyCanvas.height = Math.round(h * dpr);
    }
    const c = xyCtx;
    c.setTransform(dpr, 0, 0, dpr, 0, 0);
    c.clearRect(0, 0, w, h);
    if (!scene) return;
    const upTo = scene.scope_span_s && state && isNum(state.time_s) ? state.time_s : Infinity;
    const pts = [];
    let xmin = Infinity, xmax = -Infinity, fmin = Infinity, fmax = -Infinity;
    const stall = scene.drive && isNum(scene.drive.stall_force_N) ? scene.drive.stall_force_N : null;
    for (let k = 0; k < xy.t.length; k++) {
      if (!isNum(xy.x[k])) continue;
      const x = xy.x[k] * 1e3;
      xmin = Math.min(xmin, x); xmax = Math.max(xmax, x);
      // the asked force alone may be far beyond what the device makes: it does not set
      // the scale (it is drawn clipped at the frame) unless it is all there is
      XY.forEach((d, j) => {
        const f = xy.f[j][k];
        if (!isNum(f)) return;
        pts.push([j, x, f, xy.t[k] > upTo]);
        if (j < 2) { fmin = Math.min(fmin, f); fmax = Math.max(fmax, f); }
      });
    }
    if (!isFinite(fmin)) for (const [, , f] of pts) { fmin = Math.min(fmin, f); fmax = Math.max(fmax, f); }
    const left = 58, right = 10, top = 8, bottom = 34;
    c.fillStyle = "#8693a4"; c.strokeStyle = "#26313e"; c.lineWidth = 1;
    c.font = "11px system-ui, sans-serif";
    if (!pts.length) {
      c.textAlign = "center";
      c.fillText("no data yet", w / 2, h / 2);
      return;
    }
    if (xmax - xmin < 1e-6) { xmin -= 0.5; xmax += 0.5; }
    if (fmax - fmin < 1e-9) { fmin -= 1; fmax += 1; }
    const padF = 0.08 * (fmax - fmin); fmin -= padF; fmax += padF;
    const px = (x) => left + (x - xmin) / (xmax - xmin) * (w - left - right);
    const py = (f) => top + (fmax - f) / (fmax - fmin) * (h - top - bottom);
    c.strokeRect(left, top, w - left - right, h - top - bottom);
    c.textAlign = "center";
    for (const x of [xmin, (xmin + xmax) / 2, xmax]) c.fillText(fmt(x, 2), px(x), h - bottom + 14);
    c.fillText("position (mm)", (left + w - right) / 2, h - 4);
    c.textAlign = "right";
    for (const f of [fmin, (fmin + fmax) / 2, fmax]) c.fillText(fmt(f, 1), left - 4, py(f) + 4);
    c.save(); c.translate(12, (top + h - bottom) / 2); c.rotate(-Math.PI / 2);
    c.textAlign = "center"; c.fillText("force on TCP, +x (N)", 0, 0); c.restore();
    c.save();
    c.beginPath(); c.rect(left, top, w - left - right, h - top - bottom); c.clip();
    if (stall !== null) {
      c.strokeStyle = "#ff7043"; c.setLineDash([4, 4]);
      for (const f of [stall, -stall]) {
        if (f < fmin || f > fmax) continue;
        c.beginPath(); c.moveTo(left, py(f)); c.lineTo(w - right, py(f)); c.stroke();
      }
      c.setLineDash([]);
    }
    // a recording's rows after the playhead, faint
    for (const [j, x, f, later] of pts) {
      c.globalAlpha = later ? 0.2 : 1;
      c.fillStyle = COLORS[XY[j].column];
      c.fillRect(px(x) - 1.5, py(Math.max(fmin, Math.min(fmax, f))) - 1.5, 3, 3);
    }
    c.globalAlpha = 1;
    c.restore();
  }
  function resizeScopes() {
    for (const s of scopes) {
      const el = $("scope-" + s.def.id);
      s.plot.setSize({ width: Math.max(300, el.clientWidth - 8), height: 190 });
    }
  }

  // -- frames ----------------------------------------------------------------------
  function onHistory(h) {
    if (!scene) return;
    for (const s of scopes) for (const a of s.data) a.length = 0;
    xy = { t: [], x: [], f: XY.map(() => []) };
    for (const p of h.points) pushPoint(p);
    if (h.state) { state = h.state; fresh = true; }
  }
  function onFrame(f) {
    stats.received += 1;
    state = f.state;
    // a recording's scopes hold all of it already (its history): only the playhead moves
    if (f.scope && scene && !scene.scope_span_s) pushPoint(f.scope);
    else if (scene && scene.scope_span_s) { for (const s of scopes) s.dirty = true; xyDirty = true; }
    fresh = true;
  }

  // -- the scene canvas ------------------------------------------------------------
  const canvas = $("scene");
  // Opaque, square and unclipped: the compositor copies it without blending it over the
  // panel or masking it to rounded corners (a CSS border-radius on the canvas did both,
  // 60 times a second); its rounded corners are drawn in it, in the panel's colour.
  const ctx = canvas.getContext("2d", { alpha: false });
  let panelColor = null, sceneColor = null;
  function worldRange() {
    const lo = scene.travel_m[0], hi = scene.travel_m[1];
    const span = hi - lo;
    return [lo - 0.06 * span, hi + 0.06 * span];
  }
  function xToPx(x, w) { const [a, b] = worldRange(); return ((x - a) / (b - a)) * w; }
  function pxToX(px, w) { const [a, b] = worldRange(); return a + (px / w) * (b - a); }
  function niceCeil(v) {
    const e = Math.pow(10, Math.floor(Math.log10(v)));
    for (const m of [1, 2, 5, 10]) if (v <= m * e) return m * e;
    return 10 * e;
  }
  function clampPx(x, w) { return Math.min(w + 10, Math.max(-10, xToPx(x, w))); }
  function label(text, px, align) {
    ctx.fillStyle = "#9fdcf9";
    ctx.font = "11px system-ui, sans-serif";
    ctx.textAlign = align;
    ctx.fillText(text, px + (align === "left" ? 6 : -6), 30);
  }
  function drawRegion(o, w, h, fill, pattern) {
    const lo = isNum(o.lower_m) ? o.lower_m : o.position_m;
    const a = clampPx(isNum(lo) ? lo : -1e300, w), b = clampPx(isNum(o.upper_m) ? o.upper_m : 1e300, w);
    ctx.fillStyle = fill;
    ctx.fillRect(a, 18, b - a, h - 44);
    ctx.save();
    ctx.beginPath(); ctx.rect(a, 18, b - a, h - 44); ctx.clip();
    ctx.strokeStyle = "rgba(206, 147, 216, 0.6)";
    ctx.lineWidth = 1;
    pattern(a, b);
    ctx.restore();
    return [a, b];
  }
  function drawObject(o, w, h, trackY, tcp) {
    if (o.kind === "wall" || o.kind === undefined) {
      if (!isNum(o.position_m)) return;
      const px = xToPx(o.position_m, w);
      const k = o.stiffness_N_per_m;
      const shade = isNum(k) && k > 0 ? Math.min(1, Math.max(0, (Math.log10(k) - 2) / 5)) : 0;
      const x0 = o.side > 0 ? px : 0, x1 = o.side > 0 ? w : px;
      ctx.fillStyle = "rgba(79, 195, 247, " + (0.08 + 0.42 * shade).toFixed(3) + ")";
      ctx.fillRect(x0, 18, x1 - x0, h - 44);
      ctx.strokeStyle = "#4fc3f7";
      ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(px, 18); ctx.lineTo(px, h - 26); ctx.stroke();
      label("wall " + (isNum(k) ? fmtSig(k) + " N/m" : ""), px, o.side > 0 ? "left" : "right");
    } else if (o.kind === "spring") {
      if (!isNum(o.position_m)) return;
      const px = xToPx(o.position_m, w), y = trackY + 30;
      ctx.strokeStyle = "#a5d6a7";
      ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(px, y - 10); ctx.lineTo(px, y + 10); ctx.stroke();
      if (tcp !== null) {  // the zig-zag from the anchor to the TCP
        const end = xToPx(tcp, w), n = 10;
        ctx.lineWidth = 1.5;
        ctx.beginPath(); ctx.moveTo(px, y);
        for (let j = 1; j < n; j++) ctx.lineTo(px + (end - px) * j / n, y + (j % 2 ? -6 : 6));
        ctx.lineTo(end, y); ctx.stroke();
      }
      label("spring " + (isNum(o.stiffness_N_per_m) ? fmtSig(o.stiffness_N_per_m) + " N/m" : ""),
        px, "left");
    } else if (o.kind === "viscous") {
      const [a] = drawRegion(o, w, h, "rgba(206, 147, 216, 0.10)", (a, b) => {
        for (let y = 24; y < h - 26; y += 8) {  // streamlines: a damping fluid
          ctx.beginPath(); ctx.moveTo(a, y); ctx.lineTo(b, y); ctx.stroke();
        }
      });
      label("viscous " + (isNum(o.damping_N_s_per_m) ? fmtSig(o.damping_N_s_per_m) + " N*s/m" : ""),
        Math.max(a, 0), "left");
    } else if (o.kind === "texture" || o.kind === "detents") {
      const pitch = o.kind === "texture" ? o.wavelength_m : o.spacing_m;
      const [a, b] = drawRegion(o, w, h, "rgba(206, 147, 216, 0.08)", (a, b) => {
        if (!isNum(pitch) || pitch <= 0) return;
        const ppx = Math.abs(xToPx(pitch, w) - xToPx(0, w));
        const origin = xToPx(o.kind === "texture" ? o.lower_m : o.position_m, w);
        if (o.kind === "detents") {  // a notch mark at each detent
          for (let x = origin; x <= b + 1; x += Math.max(ppx, 2)) {
            ctx.beginPath(); ctx.moveTo(x, 18); ctx.lineTo(x, h - 26); ctx.stroke();
          }
        } else {  // the grating as a sine wave
          ctx.beginPath();
          for (let x = a; x <= b; x += 1) {
            const yy = 40 + 8 * Math.sin(2 * Math.PI * (x - origin) / Math.max(ppx, 2));
            if (x === a) ctx.moveTo(x, yy); else ctx.lineTo(x, yy);
          }
          ctx.stroke();
        }
      });
      label(o.kind, Math.max(a, 0), "left");
    } else if (o.kind === "friction-patch") {
      const [a] = drawRegion(o, w, h, "rgba(255, 183, 77, 0.10)", (a, b) => {
        ctx.strokeStyle = "rgba(255, 183, 77, 0.45)";
        for (let x = a - h; x < b; x += 10) {  // hatching: a rough surface
          ctx.beginPath(); ctx.moveTo(x, h - 26); ctx.lineTo(x + h, 18); ctx.stroke();
        }
      });
      label("friction", Math.max(a, 0), "left");
    } else if (o.kind === "virtual-mass") {
      const anchor = o.position_m;
      const at = isNum(o.mass_offset_m) && isNum(anchor) ? anchor + o.mass_offset_m : anchor;
      if (!isNum(at)) return;
      const px = xToPx(at, w), y = trackY - 46;
      if (isNum(anchor)) {
        const pa = xToPx(anchor, w);
        ctx.strokeStyle = "#8693a4";
        ctx.lineWidth = 1;
        ctx.setLineDash([3, 3]);
        ctx.beginPath(); ctx.moveTo(pa, y - 16); ctx.lineTo(pa, y + 16); ctx.stroke();
        ctx.setLineDash([]);
      }
      if (tcp !== null) {  // the virtual coupling to the TCP
        ctx.strokeStyle = "#a5d6a7";
        ctx.lineWidth = 1.5;
        ctx.beginPath(); ctx.moveTo(px, y + 12); ctx.lineTo(xToPx(tcp, w), trackY - 12); ctx.stroke();
      }
      ctx.fillStyle = "#a5d6a7";
      ctx.fillRect(px - 12, y - 12, 24, 24);
      ctx.fillStyle = "#c8e6c9";
      ctx.font = "11px system-ui, sans-serif";
      ctx.textAlign = "left";
      ctx.fillText("mass", px + 16, y + 4);
    } else if (o.kind === "button") {
      if (!isNum(o.position_m)) return;
      const px = xToPx(o.position_m, w);
      const depth = isNum(o.bottom_depth_m) ? o.bottom_depth_m : 0;
      const pb = xToPx(o.position_m + (o.side || 1) * depth, w);
      ctx.fillStyle = "rgba(239, 154, 154, 0.25)";
      ctx.fillRect(Math.min(px, pb), trackY - 40, Math.abs(pb - px), 80);
      ctx.strokeStyle = "#ef9a9a";
      ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(px, trackY - 40); ctx.lineTo(px, trackY + 40); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(pb, trackY - 40); ctx.lineTo(pb, trackY + 40); ctx.stroke();
      label("button", px, o.side > 0 ? "left" : "right");
    }
  }
  // an object as the loop renders it this tick: the scene's declaration (sent once per
  // connection) overlaid with the row's fields (frames.row_state: position_m, upper_m,
  // spacing_m, wavelength_m, side, depths, live state), its lower edge worked out from
  // them as the table holds it (a region's column 1 is its lower edge; detents start
  // half a spacing before their first notch), so that a live change moves the drawing
  function liveObject(decl, now) {
    if (!now || !isNum(now.position_m)) return decl;
    const o = Object.assign({}, decl);
    for (const [k, v] of Object.entries(now)) if (v !== null && v !== undefined) o[k] = v;
    if (o.kind === "detents") {
      if (isNum(o.spacing_m)) {
        o.lower_m = o.position_m - o.spacing_m / 2;
        if (isNum(o.upper_m)) o.count = Math.round((o.upper_m - o.lower_m) / o.spacing_m);
      }
    } else if (o.kind === "viscous" || o.kind === "texture" || o.kind === "friction-patch") {
      o.lower_m = o.position_m;  // +-1e300 for an unbounded edge: clampPx keeps it off-canvas
    }
    return o;
  }
  function drawScene() {
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr);
      canvas.height = Math.round(h * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    if (panelColor === null) {
      panelColor = getComputedStyle(canvas.parentElement).backgroundColor;
      sceneColor = getComputedStyle(document.documentElement).getPropertyValue("--scene").trim();
    }
    ctx.fillStyle = panelColor;
    ctx.fillRect(0, 0, w, h);
    ctx.fillStyle = sceneColor;
    roundRect(0, 0, w, h, 8);
    ctx.fill();
    if (!scene) return;
    const trackY = h * 0.52;
    const [lower, upper] = scene.travel_m;
    const pl = xToPx(lower, w), pu = xToPx(upper, w);

    // each object as the loop renders it this tick (ramped); before the first tick, as
    // declared: walls shaded beyond their surfaces, darker the stiffer (log scale, 1e2 to
    // 1e7 N/m); regions (viscous, texture, detents, friction patch) shaded with a pattern;
    // a spring as its anchor and a zig-zag to the TCP; a virtual mass as a block at its
    // live position; a button as its surface and travel
    const tcp = state && isNum(state.position_m) ? state.position_m : null;
    scene.objects.forEach((decl, i) => {
      const now = state && state.environment ? state.environment[i] : null;
      drawObject(liveObject(decl, now), w, h, trackY, tcp);
    });

    // the travel between the end stops, and the stops themselves
    ctx.fillStyle = "#26313e";
    ctx.fillRect(pl, trackY - 3, pu - pl, 6);
    ctx.fillStyle = "#5b6673";
    ctx.fillRect(pl - 6, trackY - 22, 6, 44);
    ctx.fillRect(pu, trackY - 22, 6, 44);

    // a millimetre scale along the bottom
    ctx.fillStyle = "#8693a4";
    ctx.strokeStyle = "#3a4553";
    ctx.lineWidth = 1;
    ctx.font = "10px system-ui, sans-serif";
    ctx.textAlign = "center";
    const spanMm = (upper - lower) * 1e3;
    const stepMm = niceCeil(spanMm / 8);
    for (let mm = Math.ceil(lower * 1e3 / stepMm) * stepMm; mm <= upper * 1e3 + 1e-9; mm += stepMm) {
      const px = xToPx(mm / 1e3, w);
      ctx.beginPath(); ctx.moveTo(px, h - 22); ctx.lineTo(px, h - 16); ctx.stroke();
      ctx.fillText(String(Number(mm.toPrecision(6))) + (Math.abs(mm - upper * 1e3) < stepMm / 2 ? " mm" : ""),
        px, h - 5);
    }
    if (!state || !isNum(state.tick)) {
      ctx.fillStyle = "#8693a4";
      ctx.font = "13px system-ui, sans-serif";
      ctx.textAlign = "center";
      ctx.fillText(ended ? "the run ended" : "waiting for the loop's first tick", w / 2, trackY - 30);
      return;
    }

    // the hand's dragged target (a dashed line) and where the hand wants to be (a ring)
    if (isNum(state.hand_target_m)) {
      const px = xToPx(state.hand_target_m, w);
      ctx.strokeStyle = "rgba(255, 183, 77, 0.55)";
      ctx.setLineDash([4, 4]);
      ctx.beginPath(); ctx.moveTo(px, 40); ctx.lineTo(px, h - 28); ctx.stroke();
      ctx.setLineDash([]);
    }
    if (isNum(state.hand_position_m)) {
      const px = xToPx(state.hand_position_m, w);
      ctx.strokeStyle = "#ffb74d";
      ctx.lineWidth = 2.5;
      ctx.beginPath(); ctx.arc(px, trackY, 13, 0, 2 * Math.PI); ctx.stroke();
    }

    // the TCP, and the two forces on it as arrows (one convention: on the TCP, +x to the
    // right): the hand's (sensed) above, the motor's (applied) below; at rest they balance
    if (isNum(state.position_m)) {
      const px = xToPx(state.position_m, w);
      const drive = state.drive || {};
      const limits = drive.limits_since_last_frame || drive.limits || [];
      const arrows = [
        { f: state.force_N, y: trackY - 34, color: "#ffb74d", text: "hand on TCP" },
        { f: state.motor_force_N, y: trackY - 58, color: limits.length ? "#ff9800" : "#ef9a9a",
          text: "motor on TCP" + (state.fault ? " (fault: zero)"
            : (limits.length ? " AT LIMIT: " + limits.map((l) => LIMIT_SHORT[l] || l).join(", ") : "")) },
      ];
      for (const a of arrows) if (isNum(a.f)) forceRef = Math.max(forceRef, niceCeil(Math.max(Math.abs(a.f), 1e-9)));
      ctx.font = "12px ui-monospace, \"DejaVu Sans Mono\", monospace";
      for (const a of arrows) {
        if (!isNum(a.f)) continue;
        const len = (a.f / forceRef) * w * 0.25;
        drawArrow(px, a.y, px + len, a.y, a.color);
        ctx.fillStyle = a.color;
        const text = a.text + " " + (a.f > 0 ? "+" : "") + fmt(a.f, 1) + " N";
        const tw = ctx.measureText(text).width;
        // beyond the arrow's head; where that leaves the canvas, behind its tail
        let right = len >= 0;
        if (right && px + len + 8 + tw > w - 4) right = false;
        else if (!right && px + len - 8 - tw < 4) right = true;
        ctx.textAlign = right ? "left" : "right";
        const from = right ? Math.max(px, px + len) + 8 : Math.min(px, px + len) - 8;
        ctx.fillText(text, from, a.y + 4);
      }
      ctx.fillStyle = state.fault ? "#ef5350" : "#eceff1";
      roundRect(px - 5, trackY - 18, 10, 36, 3);
      ctx.fill();
      ctx.fillStyle = "#8693a4";
      ctx.font = "11px system-ui, sans-serif";
      ctx.textAlign = "center";
      ctx.fillText("TCP " + fmt(state.position_m * 1e3, 2) + " mm", px, trackY + 34);
    }
    ctx.fillStyle = "#5b6673";
    ctx.font = "10px system-ui, sans-serif";
    ctx.textAlign = "left";
    ctx.fillText("forces on the TCP, +x \u2192; arrow: " + fmtSig(forceRef) + " N = "
      + Math.round(w * 0.25) + " px", 8, 12);
  }
  function roundRect(x, y, w, h, r) {
    ctx.beginPath();
    ctx.moveTo(x + r, y);
    ctx.arcTo(x + w, y, x + w, y + h, r);
    ctx.arcTo(x + w, y + h, x, y + h, r);
    ctx.arcTo(x, y + h, x, y, r);
    ctx.arcTo(x, y, x + w, y, r);
    ctx.closePath();
  }
  function drawArrow(x0, y0, x1, y1, color) {
    const dir = Math.sign(x1 - x0) || 1;
    const head = Math.min(9, Math.abs(x1 - x0));
    ctx.strokeStyle = color; ctx.fillStyle = color; ctx.lineWidth = 3;
    ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1 - dir * head, y1); ctx.stroke();
    ctx.beginPath();
    ctx.moveTo(x1, y1);
    ctx.lineTo(x1 - dir * head, y1 - 6);
    ctx.lineTo(x1 - dir * head, y1 + 6);
    ctx.closePath(); ctx.fill();
  }

  // -- dragging the hand's target --------------------------------------------------
  function pointerTarget(ev) {
    const rect = canvas.getBoundingClientRect();
    const x = pxToX(ev.clientX - rect.left, rect.width);
    // the target stays on the travel (the device cannot go beyond its end stops)
    return Math.min(scene.travel_m[1], Math.max(scene.travel_m[0], x));
  }
  canvas.addEventListener("pointerdown", (ev) => {
    if (!scene || !scene.hand_draggable || ended) return;
    canvas.setPointerCapture(ev.pointerId);
    dragging = true;
    pendingHand = pointerTarget(ev);
    ev.preventDefault();
  });
  canvas.addEventListener("pointermove", (ev) => {
    if (dragging) pendingHand = pointerTarget(ev);
  });
  const endDrag = (ev) => {
    if (!dragging) return;
    dragging = false;
    if (canvas.hasPointerCapture(ev.pointerId)) canvas.releasePointerCapture(ev.pointerId);
  };
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  $("hand-release").addEventListener("click", () => {
    pendingHand = undefined;
    send({ type: "hand", position_m: null }, "release hand");
  });

  // -- readouts and health ---------------------------------------------------------
  function updateReadouts() {
    const s = state;
    setValue("readout-tick", s.tick, isNum(s.tick) ? String(s.tick) : DASH);
    setValue("readout-time", s.time_s, withUnit(s.time_s, 3, "s"));
    setValue("readout-position", s.position_m,
      withUnit(isNum(s.position_m) ? s.position_m * 1e3 : null, 3, "mm"));
    const signed = (v, digits) => (isNum(v) ? (v > 0 ? "+" : "") + fmt(v, digits) + " N" : DASH);
    setValue("readout-force", s.force_N, signed(s.force_N, 2));
    // asked of the device: the law's force times the envelope, 0 once a fault latches; the
    // law's own figure beside it where they differ (a ramp, a fault)
    setValue("readout-force-asked", s.force_asked_N,
      s.fault ? "0 N (fault)" : signed(s.force_asked_N, 2));
    const lawDiffers = isNum(s.environment_force_N) && s.environment_force_N !== s.force_asked_N;
    setValue("readout-force-law", s.environment_force_N, lawDiffers
      ? "law: " + signed(s.environment_force_N, 1) + (s.fault ? ", not sent" : "") : "");
    $("asked-box").classList.toggle("faulted", !!s.fault);
    setValue("readout-force-applied", s.motor_force_N, signed(s.motor_force_N, 2));
    const drive = s.drive || {};
    const sceneDrive = scene && scene.drive;
    setText($("readout-force-max"), sceneDrive && isNum(sceneDrive.stall_force_N)
      ? "max at rest \u00b1" + fmt(sceneDrive.stall_force_N, 0) + " N"
        + (drive.motor_force_from === "measured current" ? "; from measured i" : "")
      : (drive.motor_force_from ? "" : "device's figures unknown"));
    // at a limit in any row since the previous frame (a brief one is not missed)
    const limits = drive.limits_since_last_frame || drive.limits || [];
    const atLimit = limits.length > 0;
    $("applied-box").classList.toggle("limit", atLimit);
    $("drive-box").classList.toggle("limit", atLimit);
    const driveEl = $("readout-drive");
    const words = (scene && scene.limit_words) || {};
    const share = isNum(drive.rows) && drive.rows > 0 && isNum(drive.rows_at_limit)
      ? " (" + Math.round(100 * drive.rows_at_limit / drive.rows) + "% of ticks)" : "";
    setText(driveEl, s.fault ? "zero: fault" : (atLimit
      ? "AT LIMIT: " + limits.map((l) => LIMIT_SHORT[l] || l).join(", ") + share
      : (isNum(s.tick) ? "within limits" : DASH)));
    if (driveEl.dataset.limits !== limits.join(",")) driveEl.dataset.limits = limits.join(",");
    driveEl.title = atLimit ? limits.map((l) => words[l] || l).join("; ")
      + ": the force applied is less than the force asked" : "";
    setValue("readout-current", s.current_A, withUnit(s.current_A, 3, "A"));
    setValue("readout-duty", s.duty, fmt(s.duty, 4));
    setValue("readout-duty-law", s.duty_controller, isNum(s.duty_controller)
      && s.duty_controller !== s.duty ? "law: " + fmt(s.duty_controller, 4) : "");
    const j = s.jitter_us || {};
    setText($("health-rate"), isNum(s.rate_hz) ? fmtSig(s.rate_hz) + " Hz" : DASH);
    setText($("health-rate-measured"),
      isNum(s.measured_rate_hz) ? s.measured_rate_hz.toFixed(2) + " Hz" : DASH);
    setText($("health-p50"), withUnit(j.p50, 0, "\u00b5s"));
    setText($("health-p99"), withUnit(j.p99, 0, "\u00b5s"));
    setText($("health-p999"), withUnit(j.p999, 0, "\u00b5s"));
    setText($("health-max"), withUnit(j.max, 1, "\u00b5s"));
    setText($("health-overruns"), isNum(s.overruns) ? String(s.overruns) : DASH);
    setText($("health-cpu"), isNum(s.cpu_load) ? (s.cpu_load * 100).toFixed(1) + " %" : DASH);
    const fault = $("health-fault");
    setText(fault, s.fault ? (s.fault_cause || "fault " + s.fault) : (s.tick === null ? DASH : "none"));
    if (fault.classList.contains("bad") !== !!s.fault) fault.classList.toggle("bad", !!s.fault);
    const estop = $("health-estop");
    setText(estop, s.estop ? "engaged" : (s.tick === null ? DASH : "off"));
    if (estop.classList.contains("bad") !== !!s.estop) estop.classList.toggle("bad", !!s.estop);
    // an emergency stop latches for the run: nothing to clear then, nor without a fault
    const clear = $("clear-fault"), noClear = !!s.estop || !s.fault || ended;
    if (clear.disabled !== noClear) clear.disabled = noClear;
    const why = ended ? "the run has ended" : (s.estop
      ? "an emergency stop latches for the rest of the run: it cannot be cleared; start a new run"
      : (s.fault ? "fault: " + (s.fault_cause || "code " + s.fault)
        + "; clearing ramps the force up again" : (isNum(s.tick) ? "no fault to clear" : "")));
    setText($("clear-why"), why);
    if (clear.title !== why) clear.title = why;
    if (scene && scene.mode === "recording") updateTimeline();
    else updateTunables();
  }

  // -- recording: the timeline -----------------------------------------------------
  let timelineActive = false, timelineSent = 0, timelineTimer = null;
  function setupTimeline(sc) {
    const tl = $("timeline");
    tl.min = String(sc.start_time_s);
    tl.max = String(sc.start_time_s + sc.duration_s);
    tl.step = String(sc.period_s);
  }
  function updateTimeline() {
    const tl = $("timeline");
    if (!timelineActive && isNum(state.time_s)) tl.value = String(state.time_s);
    const speed = $("speed");  // one playhead for every tab: show its speed
    if (isNum(state.speed) && document.activeElement !== speed
        && Number(speed.value) !== state.speed) {
      const match = [...speed.options].find((o) => Number(o.value) === state.speed);
      if (match) speed.value = match.value;
    }
    setText($("timeline-time"), withUnit(state.time_s, 3, "s") + " / "
      + withUnit(scene.start_time_s + scene.duration_s, 3, "s") + (state.playing ? "  \u25b6" : ""));
  }
  function seek(t) { timelineSent = performance.now(); send({ type: "seek", time_s: t }, "seek"); }
  $("timeline").addEventListener("pointerdown", () => { timelineActive = true; });
  for (const ev of ["pointerup", "pointercancel"])
    window.addEventListener(ev, () => { timelineActive = false; });
  $("timeline").addEventListener("input", () => {
    timelineActive = true;
    const t = Number($("timeline").value);
    clearTimeout(timelineTimer);
    const wait = 100 - (performance.now() - timelineSent);
    if (wait <= 0) seek(t); else timelineTimer = setTimeout(() => seek(t), wait);
  });
  $("timeline").addEventListener("change", () => {
    clearTimeout(timelineTimer);
    seek(Number($("timeline").value));
    timelineActive = false;
  });
  $("play").addEventListener("click", () => send({ type: "play" }, "play"));
  $("pause").addEventListener("click", () => send({ type: "pause" }, "pause"));
  $("speed").addEventListener("change", () =>
    send({ type: "speed", factor: Number($("speed").value) }, "speed"));

  // -- buttons ---------------------------------------------------------------------
  $("estop").addEventListener("click", () => send({ type: "estop" }, "emergency stop"));
  $("clear-fault").addEventListener("click", () => send({ type: "clear_fault" }, "clear fault"));
  $("scopes-pause").addEventListener("click", () => {
    scopesPaused = !scopesPaused;
    const b = $("scopes-pause");
    b.setAttribute("aria-pressed", String(scopesPaused));
    b.textContent = scopesPaused ? "resume" : "pause";
    if (!scopesPaused) for (const s of scopes) s.dirty = true;
  });

  // -- the animation loop ----------------------------------------------------------
  // a little short of 1/20 s and 1/10 s, so that 60 Hz animation frames (16.7 ms apart,
  // give or take) hit every third and sixth
  const SLOW_MS = 45, READOUT_MS = 90;
  let stateShown = true, readoutsAt = -Infinity, slowAt = -Infinity;
  function animate() {
    if (pendingHand !== undefined) {  // at most one hand message per animation frame
      send({ type: "hand", position_m: pendingHand }, "hand");
      pendingHand = undefined;
    }
    const started = performance.now();
    if (fresh && state) {
      fresh = false;
      stateShown = false;
      drawScene();
      frameCount += 1;
      $("frame-count").textContent = String(frameCount);
      stats.drawn = frameCount;
    }
    // The scopes (20 Hz) and the readouts, health and tunables (10 Hz, numbers for a
    // person) change together, on one animation frame in three: the browser composites
    // the union of what changed in a frame, so the frames between repaint only the top of
    // the page (the scene and the frame counter), not the whole of it.
    const slow = started - slowAt >= SLOW_MS;
    if (slow) {
      slowAt = started;
      if (!stateShown && state && started - readoutsAt >= READOUT_MS) {
        stateShown = true;
        readoutsAt = started;
        updateReadouts();
      }
    }
    stats.drawMs += performance.now() - started;
    if (slow) drawScopes();
    requestAnimationFrame(animate);
  }
  window.addEventListener("resize", () => { resizeScopes(); drawScene(); xyDirty = true; });
  connect();
  requestAnimationFrame(animate);
})();
