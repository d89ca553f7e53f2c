// The console's page input script (served by awp_console/console/input_channel.py).
//
// The main thread watches the operator's hands (held GUI buttons, mouse drags on the two
// knobs, held keys, the first gamepad) and posts the state to a Web Worker on every change
// and every poll. The worker owns its own WebSocket (path /awp-input) and sends one full
// snapshot every period from its own timer: a slow renderer holds up the main thread, not the
// worker, so the heartbeat stays steady. Each snapshot says how long ago the main thread last
// confirmed it (stall_ms); the server refuses stale ones. A frozen renderer process stops
// both, and the server's deadman stops the boom. The server tells the worker whether its page
// holds control ({fast: bool}); a page that does not, with nothing held on it and its main
// thread keeping up, sends every idle period only (its snapshots then only pace the display).
(function () {
  "use strict";
  const CFG = __AWP_CONFIG__;

  function workerMain() {
    let cfg = null, ws = null, state = null, lastMain = 0, seq = 0, timer = null, stopped = false;
    let fast = false, lastSent = -Infinity;
    function connect() {
      if (stopped) return;
      ws = new WebSocket(cfg.url);
      fast = false;
      ws.onopen = () => ws.send(JSON.stringify({ hello: cfg.token }));
      ws.onmessage = (e) => {
        try { const m = JSON.parse(e.data); if (typeof m.fast === "boolean") fast = m.fast; } catch (err) { /* not ours */ }
      };
      ws.onclose = () => { ws = null; if (!stopped) setTimeout(connect, 500); };
      ws.onerror = () => {};
    }
    function held(s) {
      return s.enable || s.jog.length > 0 || s.keys.length > 0 || s.pad !== null || Object.keys(s.mouse).length > 0;
    }
    function send(urgent) {
      if (ws === null || ws.readyState !== 1 || state === null) return;
      const now = performance.now();
      const stall = Math.max(0, now - lastMain);
      const idle = !fast && !held(state) && stall < cfg.stall_report_ms;
      if (!urgent && idle && now - lastSent < cfg.idle_period_ms - 0.5 * cfg.period_ms) return;
      seq += 1;
      lastSent = now;
      const msg = Object.assign({}, state, { seq: seq, stall_ms: stall, sent_ms: now });
      ws.send(JSON.stringify(msg));
    }
    onmessage = (e) => {
      const d = e.data;
      if (d.type === "start") {
        cfg = d.cfg; lastMain = performance.now(); connect();
        timer = setInterval(() => send(false), cfg.period_ms);
      } else if (d.type === "state") {
        state = d.state; lastMain = performance.now();
        if (d.urgent) send(true);
      } else if (d.type === "alive") {
        lastMain = performance.now();
      } else if (d.type === "stop") {
        stopped = true; clearInterval(timer); if (ws !== null) ws.close(); close();
      }
    };
  }

  if (window.__awpInput) window.__awpInput.stop();
  const blob = new Blob(["(" + workerMain.toString() + ")()"], { type: "text/javascript" });
  const worker = new Worker(URL.createObjectURL(blob));
  const url = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + CFG.path;
  worker.postMessage({ type: "start", cfg: { url: url, token: CFG.token, period_ms: CFG.period_ms,
                                             idle_period_ms: CFG.idle_period_ms, stall_report_ms: CFG.stall_report_ms } });

  const labels = new Set(CFG.labels);
  const keyCodes = new Set(CFG.keys);
  const buttons = new Map(); // pointerId -> label
  const drags = new Map(); // pointerId -> {name, start, now}
  const keys = new Set();
  let pad = null;

  function snapshot() {
    const jog = [], mouse = {};
    let enable = false;
    for (const label of buttons.values()) {
      if (label === CFG.enable_label) enable = true; else jog.push(label);
    }
    for (const d of drags.values()) mouse[d.name] = [d.start, d.now];
    return { jog: jog, enable: enable, mouse: mouse, keys: Array.from(keys), pad: pad };
  }
  function push(urgent) { worker.postMessage({ type: "state", state: snapshot(), urgent: urgent }); }

  function canvasAt(e) {
    const c = e.target;
    if (!(c instanceof HTMLCanvasElement)) return null;
    const r = c.getBoundingClientRect();
    if (r.width <= 0 || r.height <= 0) return null;
    return r;
  }
  function fractions(e, r) { return [(e.clientX - r.left) / r.width, (e.clientY - r.top) / r.height]; }
  function knobUnder(e, r) {
    for (const name of Object.keys(CFG.knob_spots)) {
      const s = CFG.knob_spots[name];
      const cx = r.left + (1 + s[0]) / 2 * r.width, cy = r.top + (1 + s[1]) / 2 * r.height;
      if (Math.hypot(e.clientX - cx, e.clientY - cy) <= CFG.knob_grab * r.height / 2) return name;
    }
    return null;
  }
  function busyDrag(name) { for (const d of drags.values()) if (d.name === name) return true; return false; }

  function onDown(e) {
    const b = e.target instanceof Element ? e.target.closest("button") : null;
    if (b !== null) {
      const label = b.textContent.trim();
      if (labels.has(label)) { buttons.set(e.pointerId, label); push(true); }
      return;
    }
    const r = canvasAt(e);
    if (r === null) return;
    const name = knobUnder(e, r);
    if (name === null || busyDrag(name)) return;
    // a knob grab: not a camera orbit nor a scene click
    e.stopImmediatePropagation(); e.preventDefault();
    const p = fractions(e, r);
    drags.set(e.pointerId, { name: name, start: p, now: p, rect: r });
    try { e.target.setPointerCapture(e.pointerId); } catch (err) { /* capture is a nicety */ }
    push(true);
  }
  // Chromium holds pointermove back to the next animation frame (tens of ms on a software
  // renderer, more with a core busy); pointerrawupdate (secure contexts: localhost, https)
  // arrives as soon as the main thread is free, so a knob drag is sent from it where it exists
  const RAW = "onpointerrawupdate" in window;
  function onRaw(e) {
    const d = drags.get(e.pointerId);
    if (d === undefined) return;
    d.now = fractions(e, d.rect);
    push(true);
  }
  function onMove(e) {
    const d = drags.get(e.pointerId);
    if (d === undefined) return;
    e.stopImmediatePropagation(); e.preventDefault(); // a knob drag: not a camera orbit
    const now = fractions(e, d.rect);
    if (RAW && now[0] === d.now[0] && now[1] === d.now[1]) return; // already sent
    d.now = now;
    push(true);
  }
  function onUp(e) {
    let changed = buttons.delete(e.pointerId);
    if (drags.delete(e.pointerId)) { changed = true; e.stopImmediatePropagation(); }
    if (changed) push(true);
  }
  function releaseAll() { buttons.clear(); drags.clear(); keys.clear(); push(true); }
  // the window losing focus (another window, a dialog) or the page hidden releases everything;
  // an element's blur (a re-rendered button, a click elsewhere on the page) does not: blur does
  // not bubble, but a capturing listener on window sees every element's
  function onBlur(e) { if (e.target === window) releaseAll(); }
  function onVisibility() { if (document.visibilityState === "hidden") releaseAll(); }
  function typing(e) {
    const t = e.target;
    return t instanceof HTMLElement && (t.isContentEditable || ["INPUT", "TEXTAREA", "SELECT"].includes(t.tagName));
  }
  function onKeyDown(e) {
    if (!keyCodes.has(e.code) || typing(e)) return;
    e.preventDefault();
    if (!keys.has(e.code)) { keys.add(e.code); push(true); }
  }
  function onKeyUp(e) { if (keys.delete(e.code)) push(true); }

  function pollPad() {
    let next = null;
    const pads = navigator.getGamepads ? navigator.getGamepads() : [];
    for (const g of pads) {
      if (g && g.connected && g.axes.length >= 4 && g.buttons.length >= 8) {
        next = { axes: Array.from(g.axes).slice(0, 4), b4: !!g.buttons[4].pressed, b5: !!g.buttons[5].pressed,
                 b7: Number(g.buttons[7].value) || 0, ts: Number(g.timestamp) || 0 };
        break;
      }
    }
    const changed = JSON.stringify(next) !== JSON.stringify(pad);
    pad = next;
    if (changed) push(true); else worker.postMessage({ type: "alive" });
  }
  function onPadGone() { pad = null; push(true); }

  const listeners = [["pointerdown", onDown], ["pointermove", onMove], ["pointerup", onUp],
                     ...(RAW ? [["pointerrawupdate", onRaw]] : []),
                     ["pointercancel", onUp], ["keydown", onKeyDown], ["keyup", onKeyUp],
                     ["blur", onBlur], ["gamepaddisconnected", onPadGone]];
  for (const [name, fn] of listeners) window.addEventListener(name, fn, true);
  const poll = setInterval(pollPad, CFG.period_ms);
  // frames keep their priority on a starved main thread when timers do not: say alive there too
  // (the browser's own frames, not the ones the boot script governs for the 3D view)
  const raw = window.__awpRawFrames || { request: window.requestAnimationFrame.bind(window),
                                          cancel: window.cancelAnimationFrame.bind(window) };
  const rawRaf = raw.request, rawCaf = raw.cancel;
  let raf = 0;
  const onFrame = () => { worker.postMessage({ type: "alive" }); raf = rawRaf(onFrame); };
  raf = rawRaf(onFrame);
  push(true);

  window.__awpInput = {
    stop() {
      clearInterval(poll);
      rawCaf(raf);
      for (const [name, fn] of listeners) window.removeEventListener(name, fn, true);
      worker.postMessage({ type: "stop" });
      window.__awpInput = undefined;
    },
    snapshot: snapshot,
  };
})();
