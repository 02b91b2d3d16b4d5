// armik-pin's overlay on the meshcat page (static export and live server):
// the error readout of the shown sample beside its time, camera preset
// buttons (keys f, s, t, o) and the legend. Its data is the userData.armik
// of the object at /meshcat/armik/overlay (armik_pin.viz.overlay), so the
// same script serves both pages; it waits for the data and follows updates.
(function () {
  "use strict";
  var PATH = ["meshcat", "armik", "overlay", "<object>"];
  var KEYS = { f: "front", s: "side", t: "top", o: "oblique" };
  var shown = null;
  var panel = document.createElement("div");
  panel.id = "armik-overlay";
  panel.style.cssText =
    "position:absolute;left:8px;top:8px;max-width:60vw;padding:6px 10px;background:rgba(255,255,255,0.88);" +
    "font:12px sans-serif;color:#222;border-radius:4px;z-index:10;";
  var readout = document.createElement("div");
  readout.id = "armik-readout";
  readout.style.cssText = "font:bold 13px monospace;white-space:pre;margin-bottom:4px;";
  var cameras = document.createElement("div");
  cameras.id = "armik-cameras";
  var details = document.createElement("details");
  details.id = "armik-legend-details";
  details.style.cssText = "margin-top:4px;";
  var summary = document.createElement("summary");
  summary.textContent = "legend";
  summary.style.cursor = "pointer";
  var legend = document.createElement("div");
  legend.id = "armik-legend-lines";
  details.appendChild(summary);
  details.appendChild(legend);
  panel.appendChild(readout);
  panel.appendChild(cameras);
  panel.appendChild(details);
  document.body.appendChild(panel);

  function data() {
    if (typeof viewer === "undefined" || !viewer.scene_tree) return null;
    var node = viewer.scene_tree;
    for (var p of PATH) {
      if (!node.children || !(p in node.children)) return null;
      node = node.children[p];
    }
    var u = node.object && node.object.userData;
    return u && u.armik ? u.armik : null;
  }

  function setCamera(name) {
    var d = data();
    if (!d || !d.cameras || !(name in d.cameras)) return false;
    var p = d.cameras[name];
    viewer.set_property(["Cameras", "default", "rotated", "<object>"], "position", p);
    if (viewer.controls) {
      viewer.controls.target.set(0, 0, 0);
      viewer.controls.update();
    }
    viewer.set_dirty();
    window.armik_camera = name;
    for (var b of cameras.querySelectorAll("button")) b.style.fontWeight = b.dataset.preset === name ? "bold" : "normal";
    return true;
  }
  window.armik_set_camera = setCamera;

  function build(d) {
    cameras.textContent = "view: ";
    for (var name of Object.keys(d.cameras || {})) {
      var key = Object.keys(KEYS).find(function (k) { return KEYS[k] === name; });
      var b = document.createElement("button");
      b.id = "armik-camera-" + name;
      b.dataset.preset = name;
      b.textContent = name + (key ? " (" + key + ")" : "");
      b.style.cssText = "margin-right:4px;font:11px sans-serif;cursor:pointer;";
      b.onclick = (function (n) { return function () { setCamera(n); }; })(name);
      cameras.appendChild(b);
    }
    legend.textContent = "";
    for (var line of d.legend || []) {
      var div = document.createElement("div");
      div.textContent = line;
      legend.appendChild(div);
    }
    window.armik_camera = d.preset;
  }

  // Index of the keyframe nearest to the animation's time [s].
  function nearest(times, t) {
    var lo = 0, hi = times.length - 1;
    while (hi - lo > 1) {
      var mid = (lo + hi) >> 1;
      if (times[mid] <= t) lo = mid; else hi = mid;
    }
    return Math.abs(times[hi] - t) < Math.abs(t - times[lo]) ? hi : lo;
  }

  function fmt(x) { return x === null || x === undefined ? "n/a" : x.toFixed(2); }

  // The readout of keyframe k (exposed for tests: armik_readout_text(k)).
  function text(d, k) {
    var s = "t = " + d.times[k].toFixed(2) + " s";
    if (d.live) s = "live frame " + d.live;
    if (!d.max_deg) return s + "   (no reference angles: no error to show)";
    if (d.max_deg[k] === null) return s + "   no estimate or no reference at this sample";
    s += "   joint error max " + fmt(d.max_deg[k]) + " deg, RMS " + fmt(d.rms_deg[k]) + " deg   elbow " + fmt(d.elbow_cm[k]) + " cm";
    if (d.max_deg[k] < d.coincide[0] && d.elbow_cm[k] < d.coincide[1]) s += "   = estimate and reference coincide";
    return s;
  }
  window.armik_readout_text = function (k) { var d = data(); return d ? text(d, k) : null; };

  function animationTime() {
    var a = viewer.animator;
    if (!a || !a.actions || a.actions.length === 0) return 0;
    return a.actions.reduce(function (acc, action) { return Math.max(acc, action.time); }, 0);
  }

  function tick() {
    var d = data();
    if (d && d !== shown) {
      shown = d;
      build(d);
    }
    if (d && d.times && d.times.length) {
      var k = nearest(d.times, animationTime());
      var s = text(d, k);
      if (readout.textContent !== s) readout.textContent = s;
      window.armik_frame = k;
    }
    requestAnimationFrame(tick);
  }

  document.addEventListener("keydown", function (e) {
    if (e.target && (e.target.tagName === "INPUT" || e.target.tagName === "TEXTAREA")) return;
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    var name = KEYS[e.key];
    if (name) setCamera(name);
  });
  requestAnimationFrame(tick);
})();
