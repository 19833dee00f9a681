// Scene viewer of gmark serve: draws what GET /kg/{id}/overview states, highlights what
// GET /kg/{id}/answers/{task}?asker= answers, shows what GET /kg/{id}/hypotheses/{h} traces.
// It computes nothing of its own: every value shown comes from those responses; the only
// arithmetic is drawing (metres to screen, the uncertainty halo's radius).
// Screen axes: the ego frame's x (forward) points up, y (> 0 to the right) points right.
"use strict";
(() => {
  const NS = "http://www.w3.org/2000/svg";
  const cfg = JSON.parse(document.getElementById("gmark-config").textContent);
  const $ = (id) => document.getElementById(id);
  const svg = $("bev");
  // Fill and outline tell the evidence status; a candidate (a single detection) is drawn
  // paler with a dashed outline and a "?" after the status letter.
  const STATUS = { "ego-only": "E", "partner-only": "P", cooperative: "C" };
  const REL_CODE = { frontOf: "F", behind: "B", leftOf: "L", rightOf: "R", near: "N",
    coincidesWith: "=" };
  const state = { overview: null, byIri: new Map(), agentsByIri: new Map(), asker: null,
    task: "", answer: null, selected: null, view: null, home: null };
  const api = (rest) => cfg.api + rest;
  window.gmarkView = state;  // for tests and the curious: what is drawn and answered

  function el(name, attrs, parent) {
    const node = document.createElementNS(NS, name);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (parent) parent.appendChild(node);
    return node;
  }
  function html(tag, text, cls) {
    const node = document.createElement(tag);
    if (text !== undefined) node.textContent = text;
    if (cls) node.className = cls;
    return node;
  }
  const sx = (p) => p[1];   // screen x = ego-frame y
  const sy = (p) => -p[0];  // screen y = -ego-frame x
  const deg = (yaw) => (yaw * 180) / Math.PI;
  const fmt = (v, digits = 2) => (v === null || v === undefined ? "–" : Number(v).toFixed(digits));

  class ApiError extends Error {
    constructor(status, detail) { super(detail); this.status = status; }
  }
  async function getJSON(url) {
    const r = await fetch(url, { headers: { Accept: "application/json" } });
    let body = null;
    try { body = await r.json(); } catch (_) { body = null; }
    if (!r.ok) throw new ApiError(r.status, (body && (body.detail || body.title)) || r.statusText);
    return body;
  }
  function setStatus(text) { $("status").textContent = text; }

  // ---- drawing -----------------------------------------------------------------------
  function defs() {
    const d = el("defs", {}, svg);
    const hatch = (id, angle, width) => {
      const p = el("pattern", { id, width: 1.2, height: 1.2, patternUnits: "userSpaceOnUse",
        patternTransform: `rotate(${angle})` }, d);
      el("rect", { width: 1.2, height: 1.2, class: `bg-${id}` }, p);
      el("line", { x1: 0, y1: 0, x2: 0, y2: 1.2, class: `ln-${id}`, "stroke-width": width }, p);
    };
    const solid = (id) => {
      const p = el("pattern", { id, width: 1, height: 1, patternUnits: "userSpaceOnUse" }, d);
      el("rect", { width: 1, height: 1, class: `bg-${id}` }, p);
    };
    solid("fill-ego-only");
    hatch("fill-partner-only", 45, 0.45);
    solid("fill-cooperative");
  }

  function drawAgent(a, layers) {
    const g = el("g", { class: `agent ${a.role}`, "data-agent": a.iri,
      transform: `translate(${sx([a.x_m, a.y_m])} ${sy([a.x_m, a.y_m])}) rotate(${deg(a.yaw_rad)})` },
    layers.agents);
    el("title", {}, g).textContent = `${a.id} (${a.role}) at (${fmt(a.x_m, 1)}, ${fmt(a.y_m, 1)})` +
      (a.sensor_range_m ? `, sensor range ${fmt(a.sensor_range_m, 0)} m` : "") +
      (a.latency_s ? `, message ${fmt(a.latency_s)} s old` : "");
    el("rect", { class: "body", x: -0.95, y: -2.3, width: 1.9, height: 4.6, rx: 0.4 }, g);
    el("path", { class: "nose", d: "M -0.8 -1.3 L 0 -2.9 L 0.8 -1.3 Z" }, g);
    const label = el("text", { class: "agent-label", x: 1.6, y: 0.6,
      transform: `rotate(${-deg(a.yaw_rad)})` }, g);
    label.textContent = a.id;
    if (a.sensor_range_m) {
      el("circle", { class: `range ${a.role}`, cx: sx([a.x_m, a.y_m]), cy: sy([a.x_m, a.y_m]),
        r: a.sensor_range_m, "data-range-of": a.id }, layers.ranges);
    }
    if (a.planned_trajectory.length) {
      const pts = [[a.x_m, a.y_m], ...a.planned_trajectory].map((p) => `${sx(p)},${sy(p)}`);
      const plan = el("g", { class: `plan ${a.role}`, "data-plan-of": a.id }, layers.plans);
      el("title", {}, plan).textContent = `${a.id}'s planned trajectory` +
        (a.trajectory_dt_s ? ` (a waypoint every ${a.trajectory_dt_s} s)` : "");
      el("polyline", { points: pts.join(" ") }, plan);
      for (const p of a.planned_trajectory) el("circle", { cx: sx(p), cy: sy(p), r: 0.45 }, plan);
    }
    state.agentsByIri.set(a.iri, g);
  }

  const provenanceText = (h) => (h.candidate ? `candidate, ${h.status}` : h.status);
  function hypLabel(h) {
    const by = h.supporting_agents.join(" and ");
    return `${h.class} ${h.id}, ${provenanceText(h)}, seen by ${by}, ` +
      `confidence ${fmt(h.confidence)}, uncertainty ${fmt(h.uncertainty)}`;
  }

  function drawHypothesis(h, parent) {
    const c = [h.x_m, h.y_m];
    const g = el("g", { class: `hyp prov-${h.status}${h.candidate ? " candidate" : ""}`,
      "data-hypothesis": h.iri,
      "data-id": h.id, tabindex: 0, role: "button",
      transform: `translate(${sx(c)} ${sy(c)})` }, parent);
    const radius = Math.hypot(h.length_m, h.width_m) / 2;
    el("circle", { class: "halo", r: radius * (1 + h.uncertainty) }, g);
    const box = el("g", { transform: `rotate(${deg(h.yaw_rad)})` }, g);
    el("rect", { class: "box", x: -h.width_m / 2, y: -h.length_m / 2, width: h.width_m,
      height: h.length_m, fill: `url(#fill-${h.status})` }, box);
    el("path", { class: "heading", d: `M ${-h.width_m / 4} ${-h.length_m / 2 + 0.6} ` +
      `L 0 ${-h.length_m / 2} L ${h.width_m / 4} ${-h.length_m / 2 + 0.6}` }, box);
    el("rect", { class: "ring", x: -h.width_m / 2 - 0.6, y: -h.length_m / 2 - 0.6,
      width: h.width_m + 1.2, height: h.length_m + 1.2, rx: 0.6 }, box);
    el("text", { class: "badge", y: 0.5 }, g).textContent =
      STATUS[h.status] + (h.candidate ? "?" : "");
    el("text", { class: "occ-mark", x: radius * 0.8, y: -radius * 0.8 }, g).textContent = "⊘";
    el("text", { class: "rank", x: -radius - 0.4, y: -radius * 0.6 }, g);
    el("title", {}, g).textContent = hypLabel(h);
    g.addEventListener("click", () => select(h.iri));
    g.addEventListener("keydown", (ev) => {
      if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); select(h.iri); }
    });
    state.byIri.set(h.iri, g);
  }

  function fitBox(ov) {
    const pts = [...ov.agents.map((a) => [a.x_m, a.y_m]),
      ...ov.agents.flatMap((a) => a.planned_trajectory), ...ov.hypotheses.map((h) => [h.x_m, h.y_m])];
    const xs = pts.map(sx); const ys = pts.map(sy);
    const pad = 8;
    const x0 = Math.min(...xs) - pad; const y0 = Math.min(...ys) - pad;
    return [x0, y0, Math.max(...xs) + pad - x0, Math.max(...ys) + pad - y0];
  }
  function setView(v) { state.view = v; svg.setAttribute("viewBox", v.join(" ")); }

  function draw(ov) {
    const t0 = performance.now();
    svg.textContent = "";
    defs();
    const layers = {};
    for (const name of ["ranges", "plans", "relations", "hyps", "agents"]) {
      layers[name] = el("g", { id: `layer-${name}`, class: `layer ${name}` }, svg);
    }
    for (const a of ov.agents) drawAgent(a, layers);
    const frag = document.createDocumentFragment();
    for (const h of ov.hypotheses) drawHypothesis(h, frag);
    layers.hyps.appendChild(frag);
    state.home = fitBox(ov);
    setView(state.home);
    svg.getBoundingClientRect();  // force layout so the time includes it
    return performance.now() - t0;
  }

  // ---- the asker's view: occlusion marks and relations -------------------------------
  function applyAsker() {
    const ov = state.overview;
    const who = state.asker;
    for (const h of ov.hypotheses) {
      const vis = h.visibility[who];
      const g = state.byIri.get(h.iri);
      g.classList.toggle("occluded", !!vis && vis.visibility === "occluded");
      g.setAttribute("aria-label", hypLabel(h) +
        (vis ? `, ${vis.visibility} for ${who}` : ""));
    }
    for (const a of ov.agents) {
      const g = state.agentsByIri.get(a.iri);
      g.classList.toggle("asker", a.id === who);
      g.querySelector(".agent-label").textContent = a.id === who ? `${a.id} (asker)` : a.id;
    }
    drawRelations();
  }

  function drawRelations() {
    const layer = $("layer-relations");
    layer.textContent = "";
    const ov = state.overview;
    const spatial = $("show-spatial").checked;
    const planning = $("show-planning").checked;
    const asker = ov.agents.find((a) => a.id === state.asker);
    const planKinds = ov.relation_kinds.planning;
    for (const h of ov.hypotheses) {
      const rels = h.relations[state.asker] || [];
      const g = state.byIri.get(h.iri);
      for (const k of planKinds) g.classList.toggle(`rel-${k}`, planning && rels.includes(k));
      const codes = rels.filter((r) => r in REL_CODE);
      if (!spatial || !codes.length) continue;
      const a = [asker.x_m, asker.y_m]; const b = [h.x_m, h.y_m];
      const line = el("line", { class: `relation ${codes.join(" ")}`, x1: sx(a), y1: sy(a),
        x2: sx(b), y2: sy(b), "data-relation": codes.join(" "), "data-from": h.iri,
        "data-to": asker.iri }, layer);
      el("title", {}, line).textContent = `${h.id} is ${codes.join(", ")} of ${asker.id}`;
      el("text", { class: "relation-label", x: (sx(a) + 2 * sx(b)) / 3,
        y: (sy(a) + 2 * sy(b)) / 3 }, layer).textContent = codes.map((r) => REL_CODE[r]).join("");
    }
  }

  // ---- answers -------------------------------------------------------------------------
  function clearAnswer() {
    for (const g of [...state.byIri.values(), ...state.agentsByIri.values()]) {
      g.classList.remove("answer");
      const rank = g.querySelector(".rank");
      if (rank) rank.textContent = "";
    }
    for (const n of svg.querySelectorAll(".answer-extra")) n.remove();
  }

  function pairsOf(value) {
    return Array.isArray(value) && value.length && value.every((p) => Array.isArray(p) &&
      p.length === 2 && p.every((v) => typeof v === "number")) ? value : null;
  }

  function futureOf(o) {
    const f = o.future;
    return Array.isArray(f) && f.length === 2 && f.every((v) => typeof v === "number") &&
      typeof o.x_m === "number" && typeof o.y_m === "number" ? f : null;
  }

  function showAnswer(ans) {
    clearAnswer();
    const box = $("answer");
    box.replaceChildren(html("h2", `Answer: ${ans.task.toUpperCase()} for ${ans.asker}`),
      html("p", ans.answer, "sentence"));
    const list = html("ol", undefined, "objects");
    const missing = [];
    ans.objects.forEach((o, k) => {
      const g = state.byIri.get(o.iri) || state.agentsByIri.get(o.iri);
      const item = html("li");
      const name = g && g.dataset.id ? g.dataset.id : (o.iri || "object").split("/").pop();
      const goes = futureOf(o) ? ` → (${fmt(o.future[0], 1)}, ${fmt(o.future[1], 1)}) in 3 s` +
        (o.action ? `, ${o.action}` : "") : "";
      const button = html("button", `${name}: ${o.class || o.kind || ""} at ` +
        `(${fmt(o.x_m, 1)}, ${fmt(o.y_m, 1)})${goes}`, "link");
      button.type = "button";
      item.appendChild(button);
      if (g) {
        g.classList.add("answer");
        const rank = g.querySelector(".rank");
        if (rank) rank.textContent = String(k + 1);
        if (state.byIri.has(o.iri)) button.addEventListener("click", () => select(o.iri));
      } else {
        missing.push(o);
        button.disabled = true;
        item.appendChild(html("span", " (not a drawn box)", "muted"));
      }
      list.appendChild(item);
    });
    if (ans.objects.length) box.appendChild(list);
    // objects the answer places but the overview does not draw, and trajectories it gives
    for (const o of missing) {
      if (typeof o.x_m !== "number") continue;
      const m = el("g", { class: "answer-extra mark", transform:
        `translate(${sx([o.x_m, o.y_m])} ${sy([o.x_m, o.y_m])})` }, $("layer-agents"));
      el("path", { d: "M -1.5 -1.5 L 1.5 1.5 M -1.5 1.5 L 1.5 -1.5" }, m);
    }
    for (const item of [ans, ...ans.objects]) {
      for (const [key, value] of Object.entries(item)) {
        const pts = pairsOf(value);
        if (!pts) continue;
        // a trajectory (q9 waypoints) starts where the asker is
        const cav = key === "waypoints" && state.overview
          ? state.overview.agents.find((a) => a.id === ans.asker) : null;
        const asker = cav ? [cav.x_m, cav.y_m] : null;
        const line = el("polyline", { class: "answer-extra trajectory", "data-key": key,
          points: (asker ? [asker, ...pts] : pts).map((p) => `${sx(p)},${sy(p)}`).join(" ") },
          $("layer-plans"));
        el("title", {}, line).textContent = key;
        for (const p of pts) el("circle", { class: "answer-extra waypoint", "data-key": key,
          cx: sx(p), cy: sy(p), r: 0.45 }, $("layer-plans"));
      }
    }
    // where the answer's objects go (q5–q7 "future": the 3 s position): a line and a dot
    for (const o of ans.objects) {
      const end = futureOf(o);
      if (!end) continue;
      const from = [o.x_m, o.y_m];
      const g = el("g", { class: "answer-extra future", "data-key": "future",
        "data-object": o.iri || "" }, $("layer-plans"));
      el("line", { x1: sx(from), y1: sy(from), x2: sx(end), y2: sy(end) }, g);
      el("circle", { cx: sx(end), cy: sy(end), r: 0.6 }, g);
      el("title", {}, g).textContent = `${o.action || "predicted"}: at ` +
        `(${fmt(end[0], 1)}, ${fmt(end[1], 1)}) in 3 s`;
    }
    document.body.dataset.answer = "shown";
  }

  async function ask() {
    const task = state.task;
    syncUrl();
    if (!task) {
      clearAnswer();
      $("answer").replaceChildren(html("h2", "Answer"), html("p", "Pick a task.", "muted"));
      document.body.dataset.answer = "none";
      return;
    }
    document.body.dataset.answer = "loading";
    const url = api(`/answers/${encodeURIComponent(task)}?asker=${encodeURIComponent(state.asker)}`);
    try {
      const ans = await getJSON(url);
      if (task !== state.task) return;  // a newer pick is on its way
      state.answer = ans;
      showAnswer(ans);
    } catch (err) {
      if (task !== state.task) return;
      state.answer = null;
      clearAnswer();
      const what = err instanceof ApiError && err.status >= 400 && err.status < 500
        ? `${task.toUpperCase()} is not answered by this server for ${state.asker} ` +
          `(HTTP ${err.status}): ${err.message}`
        : `The answer could not be fetched: ${err.message}`;
      $("answer").replaceChildren(html("h2", "Answer"), html("p", what, "error"));
      document.body.dataset.answer = "error";
    }
  }

  // ---- provenance trace ----------------------------------------------------------------
  function table(head, rows) {
    const t = html("table");
    const tr = html("tr");
    for (const h of head) { const th = html("th", h); th.scope = "col"; tr.appendChild(th); }
    const thead = html("thead"); thead.appendChild(tr); t.appendChild(thead);
    const body = html("tbody");
    for (const row of rows) {
      const r = html("tr");
      for (const cell of row) {
        const td = html("td");
        if (cell instanceof Node) td.appendChild(cell); else td.textContent = cell;
        r.appendChild(td);
      }
      body.appendChild(r);
    }
    t.appendChild(body);
    return t;
  }

  function occluderCell(iri) {
    if (!iri) return "–";
    if (state.byIri.has(iri)) {
      const b = html("button", state.byIri.get(iri).dataset.id, "link");
      b.type = "button";
      b.addEventListener("click", () => select(iri));
      return b;
    }
    const agent = state.overview.agents.find((a) => a.iri === iri);
    return agent ? `${agent.id} (CAV body)` : iri;
  }

  async function select(iri) {
    const h = state.overview.hypotheses.find((x) => x.iri === iri);
    if (!h) return;
    for (const g of state.byIri.values()) g.classList.remove("selected");
    const g = state.byIri.get(iri);
    g.classList.add("selected");
    if (document.activeElement !== g) g.focus({ preventScroll: true });
    state.selected = iri;
    syncUrl();
    const box = $("trace");
    box.replaceChildren(html("h2", `Provenance trace: ${h.id}`), html("p", "loading…", "muted"));
    document.body.dataset.trace = "loading";
    try {
      const t = await getJSON(api(`/hypotheses/${encodeURIComponent(h.id)}`));
      if (state.selected !== iri) return;
      const facts = html("dl", undefined, "facts");
      const fact = (k, v) => { facts.append(html("dt", k), html("dd", v)); };
      fact("hypothesis", t.hypothesis);
      fact("class", t.class || "–");
      fact("types", t.types.join(", "));
      fact("provenance", provenanceText(h));
      fact("supporting CAVs", t.supporting_agents.join(", "));
      fact("confidence", fmt(t.confidence, 3));
      fact("uncertainty", fmt(t.uncertainty, 3));
      fact("disagreement", fmt(t.disagreement, 3));
      const obs = table(["observation", "CAV", "confidence"],
        t.observations.map((o) => [o.obs_id, o.agent, fmt(o.confidence, 3)]));
      obs.className = "trace-observations";
      const vis = table(["CAV", "visibility", "occluded by"],
        Object.entries(t.visibility).map(([a, v]) => [a, v.visibility, occluderCell(v.occluded_by)]));
      vis.className = "trace-visibility";
      const rels = html("p", t.relations.filter((r) => r.predicate !== "objectClass" &&
        r.predicate !== "evidenceStatus" && r.predicate !== "provenanceAgent")
        .map((r) => `${r.predicate} ${r.object.split("/").slice(-1)[0]}`).join(" · "), "muted");
      box.replaceChildren(html("h2", `Provenance trace: ${t.id}`), facts,
        html("h3", "Observations"), obs, html("h3", "Visibility per CAV"), vis,
        html("h3", "Relations"), rels);
      document.body.dataset.trace = "shown";
    } catch (err) {
      box.replaceChildren(html("h2", `Provenance trace: ${h.id}`),
        html("p", `The trace could not be fetched (${err.message}).`, "error"));
      document.body.dataset.trace = "error";
    }
  }

  // ---- zoom, pan, URL state ------------------------------------------------------------
  function zoom(factor, cx, cy) {
    const [x, y, w, h] = state.view;
    const px = cx === undefined ? x + w / 2 : cx; const py = cy === undefined ? y + h / 2 : cy;
    setView([px - (px - x) * factor, py - (py - y) * factor, w * factor, h * factor]);
  }
  function toSvg(ev) {
    const r = svg.getBoundingClientRect();
    const [x, y, w, h] = state.view;
    const s = Math.max(w / r.width, h / r.height);  // preserveAspectRatio: meet
    const ox = x + w / 2 - (r.width * s) / 2; const oy = y + h / 2 - (r.height * s) / 2;
    return [ox + (ev.clientX - r.left) * s, oy + (ev.clientY - r.top) * s, s];
  }
  function wireNavigation() {
    svg.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      const [px, py] = toSvg(ev);
      zoom(ev.deltaY > 0 ? 1.15 : 1 / 1.15, px, py);
    }, { passive: false });
    let drag = null;
    svg.addEventListener("pointerdown", (ev) => {
      if (ev.target.closest(".hyp")) return;
      drag = { x: ev.clientX, y: ev.clientY, view: state.view, s: toSvg(ev)[2] };
      svg.setPointerCapture(ev.pointerId);
    });
    svg.addEventListener("pointermove", (ev) => {
      if (!drag) return;
      const [x, y, w, h] = drag.view;
      setView([x - (ev.clientX - drag.x) * drag.s, y - (ev.clientY - drag.y) * drag.s, w, h]);
    });
    svg.addEventListener("pointerup", () => { drag = null; });
    $("zoom-in").addEventListener("click", () => zoom(1 / 1.4));
    $("zoom-out").addEventListener("click", () => zoom(1.4));
    $("zoom-fit").addEventListener("click", () => setView(state.home));
    document.addEventListener("keydown", (ev) => {
      if (ev.target instanceof HTMLSelectElement || ev.target instanceof HTMLInputElement) return;
      if (ev.key === "+" || ev.key === "=") zoom(1 / 1.4);
      else if (ev.key === "-") zoom(1.4);
      else if (ev.key === "0") setView(state.home);
    });
  }
  function syncUrl() {
    const q = new URLSearchParams();
    if (state.asker) q.set("asker", state.asker);
    if (state.task) q.set("task", state.task);
    if (state.selected) q.set("h", state.byIri.get(state.selected).dataset.id);
    history.replaceState(null, "", `${location.pathname}?${q}`);
  }

  // ---- start ---------------------------------------------------------------------------
  async function start() {
    let ov;
    try {
      ov = await getJSON(api("/overview"));
    } catch (err) {
      setStatus(`The scene could not be loaded: ${err.message}`);
      document.body.dataset.state = "error";
      return;
    }
    state.overview = ov;
    const drawMs = draw(ov);
    state.drawMs = drawMs;
    const params = new URLSearchParams(location.search);
    const askers = $("asker");
    for (const a of ov.agents) {
      const o = html("option", `${a.id} (${a.role})`); o.value = a.id; askers.appendChild(o);
    }
    const wanted = params.get("asker");
    state.asker = ov.agents.some((a) => a.id === wanted) ? wanted : ov.ego || ov.agents[0].id;
    askers.value = state.asker;
    const task = (params.get("task") || "").toLowerCase();
    state.task = cfg.tasks.includes(task) ? task : "";
    $("task").value = state.task;
    applyAsker();
    $("show-ranges").addEventListener("change", (ev) =>
      $("layer-ranges").classList.toggle("hidden", !ev.target.checked));
    $("show-spatial").addEventListener("change", drawRelations);
    $("show-planning").addEventListener("change", drawRelations);
    askers.addEventListener("change", () => { state.asker = askers.value; applyAsker(); ask(); });
    $("task").addEventListener("change", () => { state.task = $("task").value; ask(); });
    wireNavigation();
    const counts = {};
    for (const h of ov.hypotheses) counts[h.status] = (counts[h.status] || 0) + 1;
    const candidates = ov.hypotheses.filter((h) => h.candidate).length;
    setStatus(`${ov.hypotheses.length} hypotheses (` +
      Object.entries(counts).map(([k, n]) => `${n} ${k}`).join(", ") +
      `; ${candidates} of them candidates` +
      `), ${ov.agents.length} CAVs, t = ${fmt(ov.timestamp_s)} s · drawn in ${fmt(drawMs, 1)} ms`);
    state.readyMs = performance.now();  // since navigation: page, script, overview, drawing
    document.body.dataset.state = "ready";
    const h = params.get("h");
    const hit = h && ov.hypotheses.find((x) => x.id === h);
    await Promise.all([ask(), hit ? select(hit.iri) : Promise.resolve()]);
  }
  start();
})();
