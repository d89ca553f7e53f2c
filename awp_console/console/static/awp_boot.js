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
// And a software renderer draws at most max_hz frames a second, the console's display rate: the
// twin moves only when a frame of the console arrives, so a draw in between (at 60 Hz, every
// other one) showed the same boom at SwiftShader's cost (Chromium at rest, one page: 66 -> 46 %
// of a core with the cap); a camera the user turns moves at that rate too.
// window.__awpRender reports what it did (callbacks run, frames drawn, busy time, the last
// frame's cost, software, the cap in Hz or 0).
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

  const stats = { software: softwareRenderer(), frames: 0, draws: 0, busy_ms: 0, last_ms: 0, scale: 1, max_hz: 0 };
  window.__awpRender = stats;
  // the browser's frame times are the display's vsyncs: the next draw is asked for a little
  // before its period is up, so at 30 Hz on a 60 Hz display it comes on every other vsync
  const VSYNC_SLACK_MS = 4;
  let minPeriodMs = 0;
  if (stats.software && CFG.max_hz > 0) {
    stats.max_hz = CFG.max_hz;
    minPeriodMs = 1000 / CFG.max_hz - VSYNC_SLACK_MS;
  }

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
  // Every callback asked for goes into one queue that a single browser frame runs, as the
  // browser itself does: all callbacks asked for before a frame run in it, with its time, and
  // those asked for while it runs wait for the next. The next frame is asked for once the
  // governor allows it (nextAt), so a page's several loops (the scene, a plot) stay together.
  let nextAt = 0; // performance.now() before which no frame starts (the duty)
  let nextFrameT = 0; // the frame time before which no frame runs (the cap)
  let nextId = 1;
  let queue = new Map(); // our id -> callback, in the order asked
  let timer = null; // waiting for nextAt
  let asked = null; // the browser frame asked for
  let due = new Map(); // the callbacks of the frame running (one cancelled in it does not run)
  let running = false; // a frame runs: what it asks for is scheduled when it ends

  function frame(t) {
    asked = null;
    if (queue.size === 0) return; // all cancelled
    if (t < nextFrameT) {
      // a frame time from before the cap's period ended (the browser's frame began before the
      // timer asked for it): the one after it, which runs no sooner than the period allows
      asked = raf(frame);
      return;
    }
    due = queue;
    queue = new Map();
    running = true;
    const start = performance.now();
    try {
      for (const cb of due.values()) {
        try {
          cb(t);
        } catch (err) {
          setTimeout(() => {
            throw err;
          }); // reported as the browser would, the other callbacks still run
        }
        stats.frames += 1;
      }
    } finally {
      due = new Map();
      running = false;
      const end = performance.now();
      const d = end - start;
      stats.draws += 1;
      stats.busy_ms += d;
      stats.last_ms = d;
      nextAt = end + d * (1 / CFG.duty - 1);
      nextFrameT = t + minPeriodMs;
      if (queue.size > 0) schedule();
    }
  }
  function schedule() {
    if (timer !== null || asked !== null || running) return;
    const wait = Math.max(nextAt, nextFrameT) - performance.now();
    if (wait <= 0) {
      asked = raf(frame);
    } else {
      timer = setTimeout(() => {
        timer = null;
        asked = raf(frame);
      }, wait);
    }
  }
  window.requestAnimationFrame = function (cb) {
    const id = nextId++;
    queue.set(id, cb);
    schedule();
    return id;
  };
  window.cancelAnimationFrame = function (id) {
    queue.delete(id);
    due.delete(id);
  };
  // the page input script keeps its "alive" beat on the browser's own frames
  window.__awpRawFrames = { request: raf, cancel: caf };
})();
