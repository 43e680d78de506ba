// proprio live view: one page for a running run (server-sent events) and a
// recorded one (a slider over its searches).  The data model is the server's
// RunRecord (proprio/live/record.py); everything shown is derived from it here.
// Text from the run is only ever set as textContent, never parsed as HTML.
"use strict";

(function () {
  const SVG = "http://www.w3.org/2000/svg";
  const SIDES = ["left", "right"];
  // the feet keep the colours of `proprio plot` (left blue, right red)
  const SIDE_COLOR = { left: "#1f77b4", right: "#d62728" };
  const STATUS = { S: "success", F: "failure", R: "running", I: "invalid" };
  // proprio show's status symbols (py_trees' ascii table)
  const GLYPH = { S: "o", F: "x", R: "*", I: "-" };
  const MM = 1000;
  const MIN_LOG_COST = 1e-12;
  // the page redraws at most this often (ms): a search takes a few hundred ms,
  // and the browser often shares the robot computer's cores with the search
  const MIN_RENDER_MS = 250;

  const $ = (id) => document.getElementById(id);
  const state = {
    data: null,        // the RunRecord payload
    position: null,    // view: the slider's row index; live: null (the latest)
    t0: null,          // live: the page clock at the run's start (s)
    connection: "connecting",
    closed: false,
    frame: 0,
    frameLoading: false,
    treeBuiltFor: null,
    pending: false,
  };
  const plots = { cost: null, error: null };
  window.proprioLive = { state, plots };

  // ------------------------------------------------------------------ helpers
  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function svg(tag, attrs) {
    const e = document.createElementNS(SVG, tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
    return e;
  }
  function fmt(v, nd) {
    return v === null || v === undefined || !isFinite(v) ? "-" : Number(v).toFixed(nd);
  }
  function duration(s) {
    if (s === null || s === undefined || !isFinite(s)) return "-";
    s = Math.max(0, Math.round(s));
    const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = s % 60;
    const mm = String(m).padStart(2, "0"), ss = String(sec).padStart(2, "0");
    return h ? `${h}:${mm}:${ss}` : `${m}:${ss}`;
  }
  function now() { return performance.now() / 1000; }

  // pose [x, y, z, alpha, beta, gamma], R = Rz(gamma) Ry(beta) Rx(alpha): a shoe-frame
  // point on the plate (z = 0) in the frame the pose is given in, x-y only
  function place(pose, p) {
    const [tx, ty, , a, b, g] = pose;
    const ca = Math.cos(a), sa = Math.sin(a), cb = Math.cos(b), sb = Math.sin(b);
    const cg = Math.cos(g), sg = Math.sin(g);
    return [
      cg * cb * p[0] + (cg * sb * sa - sg * ca) * p[1] + tx,
      sg * cb * p[0] + (sg * sb * sa + cg * ca) * p[1] + ty,
    ];
  }

  // ------------------------------------------------------------------ derived data
  // attempts of transitions in log order: a new name, or a search count that restarts
  let segCache = { n: -1, rows: null, segs: [] };
  function segments(rows) {
    if (segCache.rows === rows && segCache.n === rows.length) return segCache.segs;
    const segs = [];
    for (const r of rows) {
      const cur = segs[segs.length - 1];
      const last = cur ? cur.rows[cur.rows.length - 1] : null;
      const restarted = last && Number.isInteger(r.search) && Number.isInteger(last.search)
        && r.search <= last.search;
      if (!cur || cur.name !== r.transition || restarted) {
        segs.push({ name: r.transition, first: r.i, rows: [] });
      }
      segs[segs.length - 1].rows.push(r);
    }
    segs.forEach((s, k) => {
      s.last = s.rows[s.rows.length - 1].i;
      s.final = !segs.slice(k + 1).some((o) => o.name === s.name);
    });
    segCache = { n: rows.length, rows, segs };
    return segs;
  }

  // The base point of each update from the log: update u's base point is the base
  // measurement logged at u, else the trial of update u-1 that became it (the
  // trust region and Armijo accept a trial as the next base point).
  function basePoints(rows, updates) {
    const by = new Map();
    let maxU = -1;
    for (const r of rows) {
      if (!Number.isInteger(r.update)) continue;
      const e = by.get(r.update) || {};
      if (r.kind === "base") e.base = r;
      else if (r.kind === "trial") e.trial = r;
      by.set(r.update, e);
      maxU = Math.max(maxU, r.update);
    }
    const last = updates === null || updates === undefined ? maxU : updates;
    const out = [];
    for (let u = 0; u <= last; u++) {
      const here = by.get(u), prev = by.get(u - 1);
      const r = here && here.base ? here.base : u > 0 && prev && prev.trial ? prev.trial : null;
      if (r) out.push({ update: u, row: r });
    }
    return out;
  }

  function resultsByName(results) {
    const m = new Map();
    for (const r of results || []) m.set(r.name, r);
    return m;
  }

  // Everything one frame of the page shows, at the slider's position (view) or now (live).
  function derive() {
    const d = state.data;
    const rows = d.rows || [];
    const live = d.mode === "live";
    const p = state.position === null ? rows.length - 1 : state.position;
    const row = p >= 0 ? rows[p] : null;
    const segs = segments(rows);
    const seg = row ? segs.find((s) => s.first <= p && p <= s.last) : null;
    const atEnd = p === rows.length - 1;
    const following = live && state.position === null;
    const results = resultsByName(d.results);
    // results known at this position: live, all that arrived; recorded, those of the
    // transitions whose last attempt ended by p (and, at the end, every one)
    let known = [];
    if (following || atEnd) {
      known = (d.results || []).slice();
    } else {
      for (const s of segs) {
        const r = results.get(s.name);
        if (r && s.final && s.last <= p) known.push(r);
      }
    }
    let name = seg ? seg.name : null;
    if (following && d.current && d.current.name) name = d.current.name;
    const spec = (d.transitions || []).find((t) => t.name === name) || null;
    const segRows = seg && seg.name === name ? seg.rows.filter((r) => r.i <= p) : [];
    const result = seg ? results.get(seg.name) : null;
    const segDone = !!(seg && seg.final && p === seg.last && result && known.includes(result));
    let history = null;
    if (following && name && d.histories && d.histories[name]) {
      history = d.histories[name];
    }
    // live, the blackboard says how many base points there are; recorded, the result
    let updates = segDone ? result.updates : null;
    if (history && history.length && segRows.length) updates = history.length - 1;
    const bases = basePoints(segRows, updates);
    return { rows, p, row, seg, segs, segRows, bases, history, name, spec, known, live, atEnd, following };
  }

  // ------------------------------------------------------------------ header
  function renderHeader(v) {
    const d = state.data, meta = d.meta || {};
    $("task").textContent = meta.task || "waiting for the run to start";
    $("mode").textContent = v.live ? (state.closed ? "ended" : "live") : "recorded";
    $("mode").className = "mode " + (v.live ? (state.closed ? "ended" : state.connection) : "view");
    $("driver").textContent = meta.driver || "-";
    const opts = Object.entries(meta.driver_options || {}).map(([k, x]) => `${k}=${x}`);
    for (const [k, x] of Object.entries(meta.run_options || {})) {
      if (x !== null && x !== false) opts.push(`--${k} ${x}`);
    }
    $("options").textContent = opts.length ? opts.join(" ") : "defaults";
    const s = d.summary;
    let st = "";
    if (s) {
      st = s.completed ? "completed" : `stopped: ${(s.abort || {}).kind || "?"}`;
      if (s.abort && s.abort.reason && !s.completed) st += ` (${s.abort.reason})`;
    } else if (v.live) {
      st = state.closed ? "run ended" : d.meta.task ? "running" : "waiting";
    }
    $("state").textContent = st;
    $("state").className = "state " + (s && !s.completed ? "bad" : "");
    // searches and rates
    const total = v.rows.length;
    if (v.live) {
      const thisRun = total - (d.searches_before || 0);
      const elapsed = s && d.elapsed_s_final !== undefined ? d.elapsed_s_final
        : state.t0 === null ? null : now() - state.t0;
      $("elapsed").textContent = duration(elapsed);
      $("searches").textContent = d.searches_before ? `${total} (${thisRun} this run)` : `${total}`;
      $("rate").textContent = elapsed > 0 ? fmt(thisRun / (elapsed / 60), 1) : "-";
    } else {
      const t0 = total ? v.rows[0].t : null;
      const dt = v.row && t0 !== null ? v.row.t - t0 : null;
      $("elapsed").textContent = `${duration(dt)} driver time` +
        (meta.wall_s ? `, run ${duration(meta.wall_s)} wall` : "");
      $("searches").textContent = `${v.p + 1} of ${total}`;
      $("rate").textContent = meta.wall_s ? fmt(total / (meta.wall_s / 60), 1) + " (whole run)" : "-";
    }
    // goals met so far
    const met = v.known.filter((r) => r.met).length;
    const goals = $("goals-count");
    goals.textContent = `${met} of ${d.goals_total || 0}`;
    goals.className = v.known.some((r) => !r.met) ? "bad" : met ? "good" : "";
    const misses = $("misses");
    misses.replaceChildren();
    for (const r of v.known) {
      if (r.met) continue;
      const li = el("li", "miss", `${r.name} MISSED: ${(r.misses || []).join(", ") || "not met"}`);
      misses.appendChild(li);
    }
    if (d.dropped) misses.appendChild(el("li", "miss", `${d.dropped} updates not shown (queue full)`));
    for (const e of d.errors || []) misses.appendChild(el("li", "miss", `live view fault: ${e}`));
    $("transition").textContent = v.name || "-";
    $("stop-form").hidden = !v.live || state.closed || !!s;
  }

  // ------------------------------------------------------------------ tree
  function buildTree() {
    const d = state.data, box = $("tree");
    box.replaceChildren();
    state.nodes = [];
    for (const [i, n] of (d.tree || []).entries()) {
      const line = el("div", "node");
      line.dataset.index = i;
      line.dataset.name = n.name;
      if (n.transition) line.dataset.transition = n.transition;
      if (n.is_transition) line.classList.add("transition-root");
      line.style.paddingLeft = `${n.depth * 2}ch`;
      const sym = el("span", "sym", n.symbol + " ");
      const name = el("span", "name", n.name);
      const st = el("span", "st", " [-]");
      const fb = el("span", "fb", "");
      line.append(sym, name, st, fb);
      box.appendChild(line);
      state.nodes.push({ line, st, fb, node: n, status: null });
    }
    state.treeBuiltFor = d.tree;
  }

  // live: the tree's own statuses; a run directory keeps none, so the transitions'
  // are derived from the records (done: success, at the slider: running, where the
  // run stopped: failure) and the nodes inside them show "-"
  function nodeStatuses(v) {
    const d = state.data, tree = d.tree || [];
    if (v.following && d.statuses && d.statuses.length === tree.length) {
      return { letters: d.statuses, feedback: d.feedback || {}, derived: false };
    }
    const done = new Set(v.known.map((r) => r.name));
    const s = d.summary;
    const stoppedHere = s && !s.completed && v.atEnd;
    // Ctrl-C or Stop interrupts the tree (py_trees: INVALID); anything else failed it
    const abort = (s && s.abort) || {};
    const stop = abort.kind === "interrupted" ? "I" : "F";
    const feedback = {};
    const letters = tree.map((n, i) => {
      if (i === 0) return s && v.atEnd ? (s.completed ? "S" : stop) : v.row ? "R" : "I";
      if (!n.is_transition) return "I";
      if (n.name === v.name && !done.has(n.name)) {
        if (!stoppedHere) return "R";
        feedback[String(i)] = `${abort.kind}: ${abort.reason}`;
        return stop;
      }
      return done.has(n.name) ? "S" : "I";
    });
    return { letters: letters.join(""), feedback, derived: true };
  }

  function renderTree(v) {
    const d = state.data;
    if (!d.tree) { $("tree").replaceChildren(el("p", "note", "no tree yet")); return; }
    if (state.treeBuiltFor !== d.tree) buildTree();
    const { letters, feedback, derived } = nodeStatuses(v);
    const all = $("tree-all").checked;
    const note = $("tree-note");
    note.hidden = !derived;
    note.textContent = derived ? "A run directory records no node statuses: the transitions' " +
      "are derived from its records; the nodes inside them are seen live only." : "";
    let currentRoot = null;
    for (const [i, e] of state.nodes.entries()) {
      const letter = letters[i] || "I";
      if (e.status !== letter) {
        e.status = letter;
        e.line.dataset.status = STATUS[letter];
        e.st.textContent = ` [${GLYPH[letter]}]`;
      }
      const message = feedback[String(i)] || "";
      if (e.fb.textContent !== (message ? ` -- ${message}` : "")) {
        e.fb.textContent = message ? ` -- ${message}` : "";
        e.line.title = message;
      }
      const t = e.node.transition;
      const current = !!t && t === v.name;
      e.line.classList.toggle("current", current);
      e.line.hidden = !all && !!t && !current && !e.node.is_transition;
      if (current && e.node.is_transition) currentRoot = e.line;
    }
    if (currentRoot && state.scrolledTo !== v.name) {
      state.scrolledTo = v.name;
      currentRoot.scrollIntoView({ block: "nearest" });
    }
  }

  // ------------------------------------------------------------------ top view
  function renderTopView(v) {
    const d = state.data, box = $("topview");
    box.replaceChildren();
    const row = v.row, spec = v.spec, rig = d.rig;
    if (!row || !rig || !row.feet_base) {
      box.appendChild(svg("text", { x: 10, y: 20, class: "note" })).textContent = "no measurement yet";
      box.setAttribute("viewBox", "0 0 300 60");
      return;
    }
    $("cop-frame").textContent = `floating base of the ${row.base_side || "?"} foot, mm`;
    // the page's y grows downwards: draw (x, y) as (x, -y), x forward, y to the left
    const P = (xy) => [xy[0] * MM, -xy[1] * MM];
    const pts = [];
    const shapes = [];
    const goals = (spec && spec.goals) || {};
    for (const side of SIDES) {
      const shoe = rig.shoes[side], pose = row.feet_base[side];
      const target = spec && spec.feet_targets ? spec.feet_targets[side] : null;
      if (target && side !== row.base_side) {
        const poly = shoe.outline.map((q) => P(place(target, q)));
        pts.push(...poly);
        shapes.push(svg("polygon", {
          points: poly.map((q) => q.join(",")).join(" "),
          class: "shoe-target", stroke: SIDE_COLOR[side],
        }));
      }
      if (!pose) continue;
      const poly = shoe.outline.map((q) => P(place(pose, q)));
      pts.push(...poly);
      shapes.push(svg("polygon", {
        points: poly.map((q) => q.join(",")).join(" "),
        class: "shoe", stroke: SIDE_COLOR[side], fill: SIDE_COLOR[side],
      }));
      // cells, their area proportional to the force they read
      const forces = row.forces_n || [];
      shoe.cells.forEach((c, k) => {
        const f = forces[(side === "left" ? 0 : 4) + k];
        const [cx, cy] = P(place(pose, c));
        const r = Math.sqrt(Math.max(0, f || 0)) * 1.6;
        const circle = svg("circle", { cx, cy, r: Math.max(r, 0.8), class: "cell", fill: SIDE_COLOR[side] });
        circle.appendChild(svg("title")).textContent = `${side} ${shoe.cell_names[k]}: ${fmt(f, 2)} N`;
        shapes.push(circle);
      });
      const [lx, ly] = P(place(pose, [0, side === "left" ? 0.062 : -0.062]));
      const label = svg("text", { x: lx, y: ly + (side === "left" ? -2 : 6), class: "side-label",
        fill: SIDE_COLOR[side], "text-anchor": "middle" });
      label.textContent = `${side}${side === row.base_side ? " (base)" : ""}`;
      shapes.push(label);
    }
    // CoP: every search of the transition so far (thin), its base points (dots), the latest
    const path = v.segRows.filter((r) => r.cop_base).map((r) => P(r.cop_base));
    if (path.length) {
      pts.push(...path);
      shapes.push(svg("polyline", { points: path.map((q) => q.join(",")).join(" "), class: "cop-path" }));
    }
    for (const b of v.bases) {
      if (!b.row.cop_base) continue;
      const [x, y] = P(b.row.cop_base);
      shapes.push(svg("circle", { cx: x, cy: y, r: 1.6, class: "cop-base" }));
    }
    if (row.cop_base) {
      const [x, y] = P(row.cop_base);
      shapes.push(svg("circle", { cx: x, cy: y, r: 3.2, class: "cop-now" }));
    }
    if (spec && spec.cop_target_m) {
      const [x, y] = P(spec.cop_target_m);
      pts.push([x, y]);
      const g = goals.cop_mm || 0;
      if (g) shapes.push(svg("circle", { cx: x, cy: y, r: g, class: "cop-goal" }));
      shapes.push(svg("path", { d: `M${x - 4},${y - 4}L${x + 4},${y + 4}M${x - 4},${y + 4}L${x + 4},${y - 4}`,
        class: "cop-target" }));
    }
    const xs = pts.map((q) => q[0]), ys = pts.map((q) => q[1]);
    const pad = 25;
    const x0 = Math.min(...xs) - pad, x1 = Math.max(...xs) + pad;
    const y0 = Math.min(...ys) - pad, y1 = Math.max(...ys) + pad;
    box.setAttribute("viewBox", `${x0} ${y0} ${x1 - x0} ${y1 - y0}`);
    box.setAttribute("preserveAspectRatio", "xMidYMid meet");
    // a 10 mm grid under everything
    const grid = svg("g", { class: "grid" });
    for (let gx = Math.ceil(x0 / 10) * 10; gx <= x1; gx += 10) {
      grid.appendChild(svg("line", { x1: gx, y1: y0, x2: gx, y2: y1, class: gx === 0 ? "axis" : "" }));
    }
    for (let gy = Math.ceil(y0 / 10) * 10; gy <= y1; gy += 10) {
      grid.appendChild(svg("line", { x1: x0, y1: gy, x2: x1, y2: gy, class: gy === 0 ? "axis" : "" }));
    }
    box.appendChild(grid);
    for (const s of shapes) box.appendChild(s);
    const legend = svg("text", { x: x0 + 3, y: y1 - 4, class: "legend" });
    legend.textContent = "grid 10 mm; x forward (right), y left (up); × CoP target, circle its goal;" +
      " dashed: foot targets";
    box.appendChild(legend);
  }

  function renderGoalsTable(v) {
    const table = $("goals-table");
    table.replaceChildren();
    const row = v.row, spec = v.spec;
    if (!row) return;
    const goals = (spec && spec.goals) || {};
    const head = el("tr");
    for (const h of ["", "measured x, y, z (mm)", "target (mm)", "error (mm)", "goal (mm)"]) {
      head.appendChild(el("th", "", h));
    }
    table.appendChild(head);
    const add = (label, measured, target, error, goal, color) => {
      const tr = el("tr");
      const th = el("th", "", label);
      if (color) th.style.color = color;
      tr.appendChild(th);
      tr.appendChild(el("td", "", measured));
      tr.appendChild(el("td", "", target));
      const e = el("td", "", fmt(error, 1));
      if (error !== null && goal && error > goal) e.className = "bad";
      else if (error !== null && goal) e.className = "good";
      tr.appendChild(e);
      tr.appendChild(el("td", "", goal ? String(goal) : "-"));
      table.appendChild(tr);
    };
    const mm = (a, n) => (a ? a.slice(0, n).map((x) => fmt(x * MM, 1)).join(", ") : "-");
    if (spec && spec.cop_target_m) {
      add("CoP", mm(row.cop_base, 2), mm(spec.cop_target_m, 2), row.cop_error_mm, goals.cop_mm, null);
    }
    for (const side of SIDES) {
      const pose = row.feet_base ? row.feet_base[side] : null;
      const target = spec && spec.feet_targets ? spec.feet_targets[side] : null;
      if (!pose) continue;
      let err = null;
      if (target && side !== row.base_side) {
        err = Math.hypot(...[0, 1, 2].map((k) => (pose[k] - target[k]) * MM));
      }
      const tgt = side === row.base_side ? "(the floating base)" : mm(target, 3);
      add(`${side} foot`, mm(pose, 3), tgt, err, side === row.base_side ? null : goals.foot_mm,
        SIDE_COLOR[side]);
    }
  }

  // ------------------------------------------------------------------ plots
  function plotWidth(box) { return Math.max(260, box.clientWidth - 4); }

  function makePlot(box, series, yLabel, log) {
    const opts = {
      width: plotWidth(box),
      height: 190,
      scales: { x: { time: false }, y: log ? { distr: 3 } : { range: (u, lo, hi) => [0, Math.max(hi * 1.1, 1)] } },
      // updates are whole numbers
      axes: [{ label: "update", incrs: [1, 2, 5, 10, 20, 50, 100, 200, 500] }, { label: yLabel }],
      series: [{ label: "update" }, ...series],
      legend: { show: true, live: false },
      cursor: { drag: { x: false, y: false } },
    };
    return new uPlot(opts, [[], ...series.map(() => [])], box);
  }

  function ensurePlots() {
    if (typeof uPlot === "undefined") return false;
    if (!plots.cost) {
      plots.cost = makePlot($("cost-plot"), [
        { label: "cost f(q_k)", stroke: "#333", width: 1.5, points: { show: true, size: 6 } },
        { label: "cost threshold", stroke: "#999", dash: [5, 4], points: { show: false } },
      ], "cost (Eq. 1)", true);
      plots.error = makePlot($("error-plot"), [
        { label: "CoP error", stroke: "#2ca02c", width: 1.5, points: { show: true, size: 5 } },
        { label: "foot error", stroke: "#9467bd", width: 1.5, points: { show: true, size: 5 } },
        { label: "CoP goal", stroke: "#2ca02c", dash: [5, 4], points: { show: false } },
        { label: "foot goal", stroke: "#9467bd", dash: [5, 4], points: { show: false } },
      ], "error (mm)", false);
      window.addEventListener("resize", () => {
        for (const [k, box] of [["cost", "cost-plot"], ["error", "error-plot"]]) {
          plots[k].setSize({ width: plotWidth($(box)), height: 190 });
        }
      });
    }
    return true;
  }

  function renderPlots(v) {
    if (!ensurePlots()) return;
    // the cost: the blackboard's history live, else the base points of the log
    const costs = v.history ? v.history.slice() : v.bases.map((b) => b.row.cost);
    const xs = costs.map((_, k) => k);
    const thr = v.spec ? v.spec.cost_threshold : null;
    plots.cost.setData([
      xs,
      costs.map((c) => (c === null ? null : Math.max(c, MIN_LOG_COST))),
      xs.map(() => (thr ? thr : null)),
    ]);
    // updates from 0; a lone f(q_0) gets an axis of one update, not uPlot's 0-100
    plots.cost.setScale("x", { min: 0, max: Math.max(1, xs.length - 1) });
    $("cost-plot").dataset.points = String(xs.length);
    const goals = (v.spec && v.spec.goals) || {};
    const ex = v.bases.map((b) => b.update);
    plots.error.setData([
      ex,
      v.bases.map((b) => b.row.cop_error_mm),
      v.bases.map((b) => b.row.foot_error_mm),
      ex.map(() => (v.spec && v.spec.cop_target_m ? goals.cop_mm : null)),
      ex.map(() => (v.spec && Object.keys(v.spec.feet_targets || {}).length ? goals.foot_mm : null)),
    ]);
    plots.error.setScale("x", { min: 0, max: Math.max(1, ...ex) });
    $("error-plot").dataset.points = String(ex.length);
  }

  // ------------------------------------------------------------------ camera and cells
  function renderCamera(v) {
    const img = $("frame");
    let note = "";
    if (!v.live) {
      img.hidden = true;
      note = "camera frames are seen live only (a run directory keeps none)";
    } else if (!state.shownFrame) {
      note = "no frame yet (or the driver gives none)";
    } else {
      note = `frame ${state.shownFrame}`;
    }
    if (v.row && v.row.tags) note += `; tags in the measurement: ${v.row.tags.join(", ")}`;
    $("frame-note").textContent = note;
  }

  function loadFrame() {
    if (state.frameLoading || !state.frame) return;
    state.frameLoading = true;
    const n = state.frame, img = $("frame");
    img.onload = () => {
      state.frameLoading = false;
      img.hidden = false;
      img.dataset.frame = String(n);
      state.shownFrame = n;
      if (state.frame !== n) loadFrame();
    };
    img.onerror = () => { state.frameLoading = false; };
    img.src = `/frame.jpg?n=${n}`;
  }

  function renderForces(v) {
    const box = $("forces");
    box.replaceChildren();
    const row = v.row, rig = state.data.rig;
    if (!row || !row.forces_n || !rig) return;
    const max = Math.max(1, ...row.forces_n.map((f) => Math.abs(f || 0)));
    const g = row.grf_side_n || {};
    const total = (g.left || 0) + (g.right || 0);
    $("grf").textContent = `GRF ${fmt(total, 1)} N: left ${fmt(g.left, 1)}, right ${fmt(g.right, 1)}`;
    for (const side of SIDES) {
      const col = el("div", "shoe-cells");
      const share = total > 0 ? (100 * (g[side] || 0)) / total : null;
      col.appendChild(el("div", "shoe-name", `${side} ${share === null ? "" : fmt(share, 0) + " %"}`));
      col.firstChild.style.color = SIDE_COLOR[side];
      rig.shoes[side].cell_names.forEach((name, k) => {
        const f = row.forces_n[(side === "left" ? 0 : 4) + k];
        const line = el("div", "cell-line");
        const bar = el("span", "bar");
        bar.style.width = `${(100 * Math.max(0, f || 0)) / max}%`;
        bar.style.background = SIDE_COLOR[side];
        line.append(el("span", "cell-name", name), el("span", "bar-box"), el("span", "cell-f", `${fmt(f, 2)} N`));
        line.children[1].appendChild(bar);
        col.appendChild(line);
      });
      box.appendChild(col);
    }
  }

  // ------------------------------------------------------------------ slider
  function renderSlider(v) {
    const bar = $("slider-bar"), slider = $("slider");
    bar.hidden = v.live || !v.rows.length;
    if (bar.hidden) return;
    slider.max = String(v.rows.length - 1);
    if (state.position === null) state.position = v.rows.length - 1;
    slider.value = String(state.position);
    const r = v.row;
    const what = r.kind === "probe" ? `probe ${r.joint} ${r.sign > 0 ? "+" : r.sign < 0 ? "-" : ""}` : r.kind;
    $("slider-label").textContent =
      `search ${v.p + 1} of ${v.rows.length}: ${r.transition}, update ${r.update}, ${what}, cost ${fmt(r.cost, 4)}`;
  }

  // ------------------------------------------------------------------ render
  function render() {
    state.pending = false;
    state.renderedAt = now();
    if (!state.data) return;
    const t0 = performance.now();
    draw();
    state.renders = (state.renders || 0) + 1;
    state.renderMs = (state.renderMs || 0) + performance.now() - t0;
  }
  function draw() {
    const v = derive();
    renderHeader(v);
    renderSlider(v);
    renderTree(v);
    renderTopView(v);
    renderGoalsTable(v);
    renderPlots(v);
    renderCamera(v);
    renderForces(v);
    const f = $("footer");
    f.textContent = state.data.meta.out_dir ? `run directory: ${state.data.meta.out_dir}` : "";
    document.body.dataset.ready = "1";
    // the run's end drawn (its summary in): what a reader of the page may wait for
    document.body.dataset.final = state.data.summary ? "1" : "0";
  }
  function schedule() {
    if (state.pending) return;
    state.pending = true;
    const wait = Math.max(0, (state.renderedAt || 0) * 1000 + MIN_RENDER_MS - now() * 1000);
    setTimeout(() => requestAnimationFrame(render), wait);
  }
  // the clock between two searches: the header's elapsed time and rate only
  function tick() {
    if (!state.data || state.data.mode !== "live" || state.data.summary || state.pending) return;
    renderHeader(derive());
  }

  // ------------------------------------------------------------------ data sources
  function take(payload) {
    state.data = payload;
    if (payload.mode === "live" && payload.elapsed_s !== null && payload.elapsed_s !== undefined) {
      state.t0 = now() - payload.elapsed_s;
    }
    if (payload.frame && payload.frame.n) { state.frame = payload.frame.n; loadFrame(); }
    segCache = { n: -1, rows: null, segs: [] };
    schedule();
  }

  function connect() {
    const es = new EventSource("/events");
    const on = (name, fn) => es.addEventListener(name, (e) => { fn(JSON.parse(e.data)); schedule(); });
    es.onopen = () => { state.connection = "connected"; schedule(); };
    es.onerror = () => {
      if (state.closed) return;
      state.connection = "reconnecting";
      schedule();
    };
    on("init", take);
    on("tree", (m) => { state.data.tree = m.tree; });
    on("search", (m) => {
      state.data.rows.push(m.row);
      if (state.t0 === null && m.elapsed_s !== null) state.t0 = now() - m.elapsed_s;
    });
    on("statuses", (m) => {
      state.data.statuses = m.statuses;
      const fb = state.data.feedback || (state.data.feedback = {});
      for (const [k, text] of Object.entries(m.feedback_changed || {})) {
        if (text) fb[k] = text;
        else delete fb[k];
      }
      state.data.current = m.current;
      if (m.current && m.history) state.data.histories[m.current.name] = m.history;
    });
    on("transition", (m) => {
      state.data.transitions = state.data.transitions.map((t) => (t.name === m.name ? m : t));
    });
    on("result", (m) => {
      state.data.results = state.data.results.filter((r) => r.name !== m.name).concat([m]);
    });
    on("summary", (m) => {
      state.data.summary = m.summary;
      state.data.results = m.summary.transitions || state.data.results;
      state.data.elapsed_s_final = m.elapsed_s;
    });
    on("frame", (m) => { state.frame = m.n; loadFrame(); });
    on("fault", (m) => { state.data.errors = m.errors; });
    on("stopping", (m) => { $("stop-message").textContent = m.reason; });
    on("closed", () => { state.closed = true; es.close(); });
  }

  async function start() {
    $("tree-all").addEventListener("change", schedule);
    $("slider").addEventListener("input", (e) => {
      state.position = Number(e.target.value);
      schedule();
    });
    $("stop-form").addEventListener("submit", async (e) => {
      e.preventDefault();
      const token = $("stop-token").value.trim();
      const msg = $("stop-message");
      try {
        const r = await fetch("/api/stop", { method: "POST", headers: { "X-Stop-Token": token } });
        const body = await r.json();
        msg.textContent = r.ok ? "stopping: the robot holds, the summary is written" : body.error;
        msg.className = r.ok ? "" : "bad";
      } catch (err) {
        msg.textContent = `Stop failed: ${err}`;
        msg.className = "bad";
      }
    });
    setInterval(tick, 1000);
    const r = await fetch("/api/run");
    const payload = await r.json();
    if (payload.mode === "live") {
      state.data = payload;
      connect();
    } else {
      take(payload);
    }
  }

  start();
})();
