// The grasp survey page (icrcage.survey.app): fetch the next grasp, draw it as SVG, send answers.
// Every answer is stored by the server before it replies; the reply is the next state, so a
// reload, a closed tab or a restarted server resumes at the first unanswered grasp.
"use strict";
(function () {
  const root = document.getElementById("survey");
  const token = root.dataset.token;
  const kind = root.dataset.kind;
  const svg = document.getElementById("scene");
  const NS = "http://www.w3.org/2000/svg";
  let current = null;
  let busy = false;

  function setText(id, text) { document.getElementById(id).textContent = text; }

  async function api(path, body) {
    const init = { method: body === undefined ? "GET" : "POST", headers: { "X-Survey-Token": token } };
    if (body !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    const response = await fetch("/api/" + path, init);
    let data = {};
    try { data = await response.json(); } catch (e) { data = {}; }
    return { status: response.status, data: data };
  }

  function el(name, attrs) {
    const node = document.createElementNS(NS, name);
    for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
    return node;
  }

  // The object (blue polygon) and the two fingers (green circles), y up, scaled to the window
  // through the viewBox.
  function draw(grasp) {
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    const xs = grasp.vertices.map(v => v[0]), ys = grasp.vertices.map(v => v[1]);
    const minX = Math.min(...xs), maxX = Math.max(...xs), minY = Math.min(...ys), maxY = Math.max(...ys);
    const size = Math.max(maxX - minX, maxY - minY);
    const pad = 0.15 * size, r = 0.03 * size;
    svg.setAttribute("viewBox", [minX - pad, -(maxY + pad), maxX - minX + 2 * pad, maxY - minY + 2 * pad].join(" "));
    const g = el("g", { transform: "scale(1,-1)" });
    g.appendChild(el("polygon", { class: "object", points: grasp.vertices.map(v => v.join(",")).join(" "),
                                  "stroke-width": 0.006 * size }));
    grasp.contacts.forEach((p, k) => {
      const n = grasp.normals[k];
      // the finger sits just outside the surface, on the contact's outward normal
      const cx = p[0] + r * n[0], cy = p[1] + r * n[1];
      g.appendChild(el("circle", { class: "finger", cx: cx, cy: cy, r: r, "stroke-width": 0.005 * size }));
    });
    svg.appendChild(g);
    svg.dataset.grasp = String(grasp.id);  // which grasp is on screen (tests read it)
    setText("caption", "object: " + grasp.object);
  }

  function render(data) {
    if (typeof data.answered === "number") setText("progress", data.answered + " / " + data.total);
    setText("message", data.message || "");
    if (data.done) {
      current = null;
      delete svg.dataset.grasp;
      root.classList.add("done");
      setText("message", "Thank you: every grasp of the survey is labelled.");
      setText("caption", "");
      return;
    }
    root.classList.remove("done");
    if (data.grasp) {
      current = data.grasp;
      draw(current);
      const slider = document.getElementById("quality");
      if (slider) { slider.value = "0.5"; setText("quality-value", "0.50"); }
    }
  }

  async function send(body) {
    if (busy) return;
    busy = true;
    try {
      const { status, data } = await api(body === null ? "undo" : "answer", body === null ? {} : body);
      if (status === 200 || status === 409) render(data);
      else setText("message", "not stored: " + (data.error || ("HTTP " + status)));
    } catch (e) {
      setText("message", "the server cannot be reached: your answer was not stored, try again");
    } finally {
      busy = false;
    }
  }

  function answer(value) {
    if (!current) return;
    send({ grasp: current.id, value: value, shown_at: current.shown_at });
  }

  if (kind === "expert") {
    const buttons = Array.from(document.querySelectorAll("button.label"));
    buttons.forEach(b => b.addEventListener("click", () => answer(Number(b.dataset.value))));
    document.getElementById("undo").addEventListener("click", () => send(null));
    document.addEventListener("keydown", e => {
      if (e.repeat || e.altKey || e.ctrlKey || e.metaKey) return;
      const k = "12345".indexOf(e.key);
      if (k >= 0) { e.preventDefault(); answer(Number(buttons[k].dataset.value)); }
    });
  } else {
    const slider = document.getElementById("quality");
    slider.addEventListener("input", () => setText("quality-value", Number(slider.value).toFixed(2)));
    document.getElementById("submit").addEventListener("click", () => answer(Number(slider.value)));
    document.getElementById("skip").addEventListener("click", () => {
      if (current) send({ grasp: current.id, skip: true, shown_at: current.shown_at });
    });
  }

  (async function start() {
    try {
      const { status, data } = await api("next");
      if (status === 200) render(data); else setText("message", data.error || ("HTTP " + status));
    } catch (e) {
      setText("message", "the server cannot be reached");
    }
  })();
})();
