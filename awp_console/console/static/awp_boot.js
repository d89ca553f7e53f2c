// The console's boot script: runs in <head> before viser's client (web.py inserts it into the
// page), so it governs every frame the 3D view draws.
//
// A GPU-less PC draws WebGL in software (SwiftShader, llvmpipe): one frame of the boom at full
// resolution costs the page's main thread 100-400 ms on a loaded 2-core machine, and a main
// thread that is drawing does not see the operator's hand (a released button, a key). Two
// measures keep it responsive, both off on a real GPU:
//  - resolution: a software renderer draws at RENDER_SCALE of the device pixel ratio (viser's
//    own "fixedDpr" setting, given in the address unless the user set one);
//  - duty: after a frame that took d ms, the next waits at least d / DUTY - d ms, so frames take
//    at most DUTY of the main thread whatever the machine; a fast GPU (d ~ 2 ms) is unaffected.
// window.__awpRender reports what it did (frames, busy time, the last frame's cost, software).
(function () {
  "use strict";
  const CFG = __AWP_BOOT_CONFIG__;

  function softwareRenderer() {
    try {
      const gl = document.createElement("canvas").getContext("webgl");
      if (gl === null) return true;
      const ext = gl.getExtension("WEBGL_debug_renderer_info");
      const name = ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
      const lose = gl.getExtension("WEBGL_lose_context");
      if (lose) lose.loseContext();
      return /swiftshader|llvmpipe|softpipe|software|microsoft basic render/i.test(String(name));
    } catch (err) {
      return false;
    }
  }

  const stats = { software: softwareRenderer(), frames: 0, busy_ms: 0, last_ms: 0, scale: 1 };
  window.__awpRender = stats;

  if (stats.software) {
    const url = new URL(window.location.href);
    if (!url.searchParams.has("fixedDpr")) {
      stats.scale = CFG.render_scale;
      url.searchParams.set("fixedDpr", String(CFG.render_scale * (window.devicePixelRatio || 1)));
      window.history.replaceState(window.history.state, "", url.toString());
    }
  }

  const raf = window.requestAnimationFrame.bind(window);
  const caf = window.cancelAnimationFrame.bind(window);
  let nextAt = 0; // performance.now() before which no frame starts
  let nextId = 1;
  const waiting = new Map(); // our id -> {timer} or {raf}

  function run(id, cb, t) {
    waiting.delete(id);
    const start = performance.now();
    try {
      cb(t);
    } finally {
      const end = performance.now();
      const d = end - start;
      stats.frames += 1;
      stats.busy_ms += d;
      stats.last_ms = d;
      nextAt = Math.max(nextAt, end + d * (1 / CFG.duty - 1));
    }
  }
  window.requestAnimationFrame = function (cb) {
    const id = nextId++;
    const wait = nextAt - performance.now();
    if (wait <= 0) {
      waiting.set(id, { raf: raf((t) => run(id, cb, t)) });
    } else {
      const timer = setTimeout(() => {
        waiting.set(id, { raf: raf((t) => run(id, cb, t)) });
      }, wait);
      waiting.set(id, { timer: timer });
    }
    return id;
  };
  window.cancelAnimationFrame = function (id) {
    const w = waiting.get(id);
    if (w === undefined) return;
    waiting.delete(id);
    if (w.timer !== undefined) clearTimeout(w.timer);
    if (w.raf !== undefined) caf(w.raf);
  };
  // the page input script keeps its "alive" beat on the browser's own frames
  window.__awpRawFrames = { request: raf, cancel: caf };
})();
