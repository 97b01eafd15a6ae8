// hybridvr view: the page (and the Jupyter widget) around the frames the server renders.
// The server owns the state and the camera: the page sends mouse deltas and control
// changes, and shows the frames and messages that come back. One transport object
// (a websocket here, the widget's comm in Jupyter) carries both ways.
"use strict";

function hybridvrViewer(root, transport) {
  const $ = (id) => root.querySelector("#" + id);
  const frame = $("frame"), status = $("status"), message = $("message");
  const editor = $("opacity-editor"), ctx = editor.getContext("2d");
  let state = null, summary = null, frameUrl = null, messageTimer = null;

  // ---- messages in -------------------------------------------------------------------
  function show(text, kind) {
    message.textContent = text;
    message.className = kind || "";
    message.hidden = false;
    clearTimeout(messageTimer);
    messageTimer = setTimeout(() => { message.hidden = true; }, kind === "info" ? 6000 : 15000);
  }

  function setOptions(select, values, current) {
    select.replaceChildren(...values.map((v) => { const o = document.createElement("option"); o.textContent = v; return o; }));
    if (current !== undefined && !values.includes(current)) {
      const o = document.createElement("option"); o.textContent = current; select.append(o);
    }
    select.value = current;
  }

  // A text box being typed in keeps its text (the state may come back while typing).
  const put = (id, value) => { const el = $(id); if (el !== document.activeElement) el.value = value; };

  function applyState(s) {
    state = s;
    setOptions($("field"), s.fields.length ? s.fields : [s.field], s.field);
    setOptions($("colormap"), colormaps, s.colormap);
    $("scale").value = s.scale;
    $("sampler").value = s.sampler;
    put("samples", s.samples);
    put("width", s.size[0]);
    put("height", s.size[1]);
    put("range-lo", s.range ? s.range[0] : "");
    put("range-hi", s.range ? s.range[1] : "");
    put("opacity", s.opacity ? s.opacity.map((p) => `${+p[0].toPrecision(6)}:${+p[1].toFixed(4)}`).join(",") : "");
    frame.style.width = s.size[0] + "px";
    frame.style.height = s.size[1] + "px";
    showCamera(s.camera);
    drawEditor();
  }

  function showCamera(c) {
    const f = (v) => v.map((x) => x.toPrecision(4)).join(", ");
    $("camera").textContent = `position    ${f(c.position)}\nfocal point ${f(c.focal_point)}\nview up     ${f(c.view_up)}`;
  }

  let colormaps = [];
  let pendingHeader = null;
  function receive(msg, buffer) {
    if (msg.type === "frame") {
      if (buffer) showFrame(msg, buffer); else pendingHeader = msg;
    } else if (msg.type === "state") {
      colormaps = msg.colormaps || colormaps;
      applyState(msg.state);
    } else if (msg.type === "summary") {
      summary = msg;
      drawEditor();
    } else if (msg.type === "error") {
      inFlight = false;
      show(msg.message);
      flush();
    } else if (msg.type === "saved") {
      show("saved " + msg.files.join(", ") + ` (${msg.keyframes} key frame${msg.keyframes > 1 ? "s" : ""})`, "info");
    }
  }
  transport.onmessage = (msg, buffer) => {
    if (buffer && pendingHeader) { const h = pendingHeader; pendingHeader = null; showFrame(h, buffer); return; }
    receive(msg, buffer);
  };

  function showFrame(header, buffer) {
    const url = URL.createObjectURL(new Blob([buffer], { type: header.mime }));
    frame.onload = () => {
      if (frameUrl) URL.revokeObjectURL(frameUrl);
      frameUrl = url;
      frame.dataset.frameId = header.id;
      frame.dataset.quality = header.quality;
    };
    frame.src = url;
    if (header.quality === "full") {  // a preview is smaller: it is shown at the full frame's size
      frame.style.width = header.width + "px";
      frame.style.height = header.height + "px";
    }
    status.textContent = `${header.quality} ${header.width}x${header.height} - ${header.seconds.toFixed(3)} s ` +
      `after the event (render ${header.render_seconds.toFixed(3)} s) - frame ${header.id}`;
    if (state) { state.camera = header.camera; }
    showCamera(header.camera);
    inFlight = false;
    flush();
  }

  // ---- mouse on the frame: orbit, pan, zoom (VTK trackball camera) --------------------
  let drag = null, inFlight = false, wheelSteps = 0;
  const accumulated = { dx: 0, dy: 0 };
  function flush() {
    if (inFlight) return;
    if (drag && (accumulated.dx || accumulated.dy)) {
      const r = frame.getBoundingClientRect();
      transport.send({ type: "interact", action: drag.action, dx: accumulated.dx, dy: accumulated.dy,
                       width: r.width, height: r.height });
      accumulated.dx = accumulated.dy = 0;
      inFlight = true;
    } else if (wheelSteps) {
      transport.send({ type: "interact", action: "dolly", steps: wheelSteps });
      wheelSteps = 0;
      inFlight = true;
    }
  }
  frame.addEventListener("contextmenu", (e) => e.preventDefault());
  frame.addEventListener("pointerdown", (e) => {
    const action = (e.button === 0 && !e.shiftKey) ? "orbit" : "pan";
    drag = { action, x: e.clientX, y: e.clientY };
    frame.setPointerCapture(e.pointerId);
    frame.style.cursor = "grabbing";
    e.preventDefault();
  });
  frame.addEventListener("pointermove", (e) => {
    if (!drag) return;
    accumulated.dx += e.clientX - drag.x;
    accumulated.dy += e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    flush();
  });
  function endDrag(e) {
    if (!drag) return;
    inFlight = false;
    flush();
    drag = null;
    frame.style.cursor = "grab";
    transport.send({ type: "end" });
  }
  frame.addEventListener("pointerup", endDrag);
  frame.addEventListener("pointercancel", endDrag);
  frame.addEventListener("wheel", (e) => {
    e.preventDefault();
    wheelSteps += e.deltaY < 0 ? 1 : -1;  // forward (away from the user) moves in
    flush();
  }, { passive: false });

  // ---- controls -----------------------------------------------------------------------
  const set = (changes) => transport.send({ type: "set", changes });
  $("field").addEventListener("change", (e) => set({ field: e.target.value, opacity: null, range: null }));
  $("colormap").addEventListener("change", (e) => set({ colormap: e.target.value }));
  $("scale").addEventListener("change", (e) => {
    // Points and a range at values <= 0 have no place on a log scale: back to the defaults.
    const changes = { scale: e.target.value };
    if (e.target.value === "log" && state) {
      if (state.opacity && state.opacity.some((p) => p[0] <= 0)) changes.opacity = null;
      if (state.range && state.range[0] <= 0) changes.range = null;
    }
    set(changes);
  });
  $("sampler").addEventListener("change", (e) => set({ sampler: e.target.value }));
  $("samples").addEventListener("change", (e) => set({ samples: e.target.value }));
  for (const id of ["width", "height"]) {
    $(id).addEventListener("change", () => set({ size: [$("width").value, $("height").value] }));
  }
  for (const id of ["range-lo", "range-hi"]) {
    $(id).addEventListener("change", () => {
      // One side typed, the other empty: the empty one is the field's end there.
      const lo = $("range-lo").value.trim(), hi = $("range-hi").value.trim();
      const [flo, fhi] = summary ? summary.range : ["", ""];
      set({ range: lo === "" && hi === "" ? null : [lo === "" ? flo : lo, hi === "" ? fhi : hi] });
    });
  }
  $("opacity").addEventListener("change", (e) => set({ opacity: e.target.value.trim() || null }));
  $("reset").addEventListener("click", () => transport.send({ type: "reset" }));
  $("save").addEventListener("click", () => transport.send({ type: "save", name: $("save-name").value.trim() }));

  // ---- the opacity editor: control points over a histogram of the field ---------------
  // x in "display units" (log10 of the value with scale log), y the opacity.
  const pad = 6;
  const toDisplay = (v) => (state && state.scale === "log") ? Math.log10(v) : v;
  const fromDisplay = (d) => (state && state.scale === "log") ? Math.pow(10, d) : d;
  function domain() {
    if (!summary) return [0, 1];
    const lo = toDisplay(summary.range[0]), hi = toDisplay(summary.range[1]);
    return hi > lo ? [lo, hi] : [lo - 0.5, lo + 0.5];
  }
  function points() {
    if (state && state.opacity) return state.opacity.map((p) => [p[0], p[1]]);
    return summary ? [[summary.range[0], 0], [summary.range[1], 1]] : [];
  }
  const xOf = (v) => { const [lo, hi] = domain(); return pad + (toDisplay(v) - lo) / (hi - lo) * (editor.width - 2 * pad); };
  const yOf = (a) => editor.height - pad - a * (editor.height - 2 * pad);
  const valueAt = (x) => { const [lo, hi] = domain(); return fromDisplay(lo + (x - pad) / (editor.width - 2 * pad) * (hi - lo)); };
  const alphaAt = (y) => Math.min(1, Math.max(0, (editor.height - pad - y) / (editor.height - 2 * pad)));

  function drawEditor() {
    ctx.clearRect(0, 0, editor.width, editor.height);
    if (summary && summary.counts.length) {
      const max = Math.max(...summary.counts.map((c) => Math.log1p(c)));
      const w = (editor.width - 2 * pad) / summary.counts.length;
      ctx.fillStyle = "#4a4c57";
      summary.counts.forEach((c, i) => {
        const h = max > 0 ? Math.log1p(c) / max * (editor.height - 2 * pad) : 0;
        ctx.fillRect(pad + i * w, editor.height - pad - h, Math.max(1, w - 1), h);
      });
    }
    const p = points();
    ctx.strokeStyle = "#e8e8e8"; ctx.fillStyle = "#ffcc33"; ctx.lineWidth = 1.5;
    ctx.beginPath();
    p.forEach(([v, a], i) => { const x = xOf(v), y = yOf(a); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
    ctx.stroke();
    for (const [v, a] of p) { ctx.beginPath(); ctx.arc(xOf(v), yOf(a), 4, 0, 2 * Math.PI); ctx.fill(); }
  }

  let moving = null;
  function nearest(e) {
    const r = editor.getBoundingClientRect(), x = e.clientX - r.left, y = e.clientY - r.top;
    const p = points();
    let best = -1, distance = 8;
    p.forEach(([v, a], i) => { const d = Math.hypot(xOf(v) - x, yOf(a) - y); if (d < distance) { best = i; distance = d; } });
    return { p, best, x, y };
  }
  function sendPoints(p) {
    p.sort((a, b) => a[0] - b[0]);
    if (state) state.opacity = p;
    drawEditor();
    set({ opacity: p });
  }
  editor.addEventListener("contextmenu", (e) => {
    e.preventDefault();
    const { p, best } = nearest(e);
    if (best >= 0 && p.length > 1) { p.splice(best, 1); sendPoints(p); }
  });
  editor.addEventListener("pointerdown", (e) => {
    if (e.button !== 0 || !summary) return;
    const { p, best, x, y } = nearest(e);
    if (best >= 0) moving = { p, index: best };
    else { p.push([valueAt(x), alphaAt(y)]); p.sort((a, b) => a[0] - b[0]); moving = { p, index: p.findIndex((q) => q[0] === valueAt(x)) }; }
    editor.setPointerCapture(e.pointerId);
    if (state) state.opacity = p;
    drawEditor();
  });
  editor.addEventListener("pointermove", (e) => {
    if (!moving) return;
    const r = editor.getBoundingClientRect(), p = moving.p, i = moving.index;
    const lo = i > 0 ? p[i - 1][0] : -Infinity, hi = i < p.length - 1 ? p[i + 1][0] : Infinity;
    p[i] = [Math.min(hi, Math.max(lo, valueAt(e.clientX - r.left))), alphaAt(e.clientY - r.top)];
    if (state) state.opacity = p;
    drawEditor();
  });
  editor.addEventListener("pointerup", () => { if (moving) { sendPoints(moving.p); moving = null; } });

  transport.start();
  return () => transport.close();
}

// The page's transport: a websocket to /ws with the page's token.
function hybridvrPageTransport() {
  const token = new URLSearchParams(location.search).get("token") || "";
  const t = { onmessage: null };
  let header = null, ws = null;
  const statusLine = () => document.getElementById("status");
  t.start = () => {
    ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws?token=${encodeURIComponent(token)}`);
    ws.binaryType = "arraybuffer";
    ws.onmessage = (e) => {
      if (typeof e.data === "string") {
        const msg = JSON.parse(e.data);
        if (msg.type === "frame") header = msg; else t.onmessage(msg, null);
      } else if (header) {
        const h = header; header = null; t.onmessage(h, e.data);
      }
    };
    ws.onclose = () => { statusLine().textContent = "disconnected: the viewer has ended (or the network went away)"; };
  };
  t.send = (msg) => { if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg)); };
  t.close = () => ws && ws.close();
  return t;
}
