// report.html's corrections: windows marked "not a window", boxes drawn on frames, saved as
// corrections.json for `count ... corrections=FILE`. Runs from file:// with no network.
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("count-data").textContent);
  var removed = new Set();
  var added = [];  // {frame, box: [x1, y1, x2, y2]} in the frame's own pixels

  function byWindow(id) {
    return document.querySelectorAll('[data-window-id="' + id + '"]');
  }

  function refresh() {
    var ids = Array.from(removed).sort(function (a, b) { return a - b; });
    document.getElementById("removed-list").textContent = ids.length ? ids.join(", ") : "none";
    document.getElementById("added-count").textContent = String(added.length);
    document.getElementById("corrected-windows").textContent = String(data.windows.length - ids.length);
  }

  function toggle(id) {
    id = Number(id);
    if (removed.has(id)) { removed.delete(id); } else { removed.add(id); }
    byWindow(id).forEach(function (el) {
      el.classList.toggle("removed", removed.has(id));
      if (el.classList.contains("toggle-remove")) { el.textContent = removed.has(id) ? "is a window" : "not a window"; }
    });
    refresh();
  }

  document.querySelectorAll("#elevation .window").forEach(function (el) {
    el.addEventListener("click", function () { toggle(el.getAttribute("data-window-id")); });
  });
  document.querySelectorAll(".toggle-remove").forEach(function (el) {
    el.addEventListener("click", function () { toggle(el.getAttribute("data-window-id")); });
  });
  document.getElementById("show-rejected").addEventListener("change", function (e) {
    document.getElementById("rejected-layer").classList.toggle("hidden", !e.target.checked);
  });
  document.querySelectorAll("a.ref").forEach(function (a) {  // a warning's window: shown where it is
    a.addEventListener("click", function () {
      var ref = a.getAttribute("data-ref");
      if (/^r\d+$/.test(ref)) { document.getElementById("show-rejected").checked = true;
        document.getElementById("rejected-layer").classList.remove("hidden"); return; }
      byWindow(ref).forEach(function (el) {
        el.classList.add("flash");
        setTimeout(function () { el.classList.remove("flash"); }, 1500);
      });
    });
  });

  // a drag on a frame draws a box in that frame's pixels (the SVG's viewBox is the frame's size)
  function framePoint(svg, ev) {
    var p = svg.createSVGPoint();
    p.x = ev.clientX; p.y = ev.clientY;
    var q = p.matrixTransform(svg.getScreenCTM().inverse());
    var size = data.frames[svg.getAttribute("data-frame")];
    return [Math.min(Math.max(q.x, 0), size[0]), Math.min(Math.max(q.y, 0), size[1])];
  }
  var NS = "http://www.w3.org/2000/svg";
  document.querySelectorAll(".frame-svg").forEach(function (svg) {
    var start = null, rect = null;
    svg.addEventListener("mousedown", function (ev) {
      ev.preventDefault();
      start = framePoint(svg, ev);
      rect = document.createElementNS(NS, "rect");
      svg.querySelector(".added").appendChild(rect);
    });
    svg.addEventListener("mousemove", function (ev) {
      if (!start) { return; }
      var p = framePoint(svg, ev);
      rect.setAttribute("x", Math.min(start[0], p[0])); rect.setAttribute("y", Math.min(start[1], p[1]));
      rect.setAttribute("width", Math.abs(p[0] - start[0])); rect.setAttribute("height", Math.abs(p[1] - start[1]));
    });
    function finish(ev) {
      if (!start) { return; }
      var p = framePoint(svg, ev);
      var box = [Math.min(start[0], p[0]), Math.min(start[1], p[1]), Math.max(start[0], p[0]), Math.max(start[1], p[1])]
        .map(function (v) { return Math.round(v * 10) / 10; });
      start = null;
      if (box[2] - box[0] < 4 || box[3] - box[1] < 4) { rect.remove(); return; }  // a click, not a box
      rect.setAttribute("x", box[0]); rect.setAttribute("y", box[1]);
      rect.setAttribute("width", box[2] - box[0]); rect.setAttribute("height", box[3] - box[1]);
      var entry = {frame: svg.getAttribute("data-frame"), box: box};
      added.push(entry);
      rect.addEventListener("dblclick", function () {  // a double click takes a drawn box back
        added.splice(added.indexOf(entry), 1); rect.remove(); refresh();
      });
      refresh();
    }
    svg.addEventListener("mouseup", finish);
    svg.addEventListener("mouseleave", finish);
  });

  document.getElementById("save-corrections").addEventListener("click", function () {
    var doc = {remove: Array.from(removed).sort(function (a, b) { return a - b; }), add: added,
               sha256: data.count_sha256};
    var blob = new Blob([JSON.stringify(doc, null, 1) + "\n"], {type: "application/json"});
    var a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "corrections.json";
    document.body.appendChild(a);
    a.click();
    setTimeout(function () { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
  });
  refresh();
})();
