// demosift review: the expert's page. No build step, no dependencies.
//
// State lives on the server (SQLite); this page keeps a copy of the review order and of the
// decisions, sends every change at once (at most one request in flight, the latest value per
// frame wins), and polls the journal so two tabs see each other's work.
"use strict";

(() => {
  const params = new URLSearchParams(location.search);
  const TOKEN = params.get("token") || "";
  const CLIENT = sessionStorage.getItem("review-client") || `tab-${Math.random().toString(36).slice(2, 10)}`;
  sessionStorage.setItem("review-client", CLIENT);
  const PAGE = 500;
  const POLL_MS = 2000;
  const ROW_H = 24;
  const DEAD_ZONE = 0.15;
  const STEP = 0.05;        // an arrow key moves the control by 5% of its range
  const FINE_STEP = 0.01;   // with Shift, 1%

  const $ = (id) => document.getElementById(id);
  // what tests and measurements read: readiness, timings, save counts
  const stats = (window.__review = {
    ready: false, readyMs: null, firstFrameMs: null, latencies: [], saves: 0, errors: [],
    idle: () => inflight === null && pending.size === 0,
    currentRow: () => (current ? current.row : null),
    decisionOf: (row) => decisions.get(row) || null,
  });

  // ------------------------------------------------------------------ state
  let S = null;                 // /api/session
  const order = { row: [], episode: [], frame: [], score: [] };
  const rankOf = new Map();     // row -> position in the review order
  const decisions = new Map();  // row -> {decision, action}
  let journalId = 0;
  let reviewed = 0;
  let current = null;           // /api/frames/<row> of the frame shown
  let draft = null;             // corrected control being set (array), or null
  let stickDraft = null;        // control held on the gamepad stick, or null
  let dragging = false;
  const undoStack = [];
  const pending = new Map();    // row -> {body, t0}: the next write per frame
  let inflight = null;          // row being written
  const ackedAt = new Map();    // row -> journal id when this tab's last write to it was saved
  let frameRequest = null;
  const fixInputs = [];         // one number box per action dimension (exact entry)

  // ------------------------------------------------------------------ http
  async function api(path, opts = {}) {
    const headers = { ...(opts.headers || {}) };
    if (opts.write) {
      headers["X-Review-Token"] = TOKEN;
      headers["X-Review-Client"] = CLIENT;
    }
    if (opts.body !== undefined) headers["Content-Type"] = "application/json";
    const res = await fetch(path, {
      method: opts.method || "GET",
      headers,
      body: opts.body === undefined ? undefined : JSON.stringify(opts.body),
      signal: opts.signal,
    });
    let doc = null;
    try { doc = await res.json(); } catch (_) { /* not JSON */ }
    if (!res.ok) {
      const err = new Error((doc && doc.error) || `${res.status} ${res.statusText}`);
      err.status = res.status;
      throw err;
    }
    return doc;
  }

  function setStatus(text, kind = "") {
    const el = $("save-status");
    el.textContent = text;
    el.className = kind;
  }

  // ------------------------------------------------------------------ geometry of the pad
  const dim = () => S.action_dim;
  const low = (j) => S.action_low[j];
  const high = (j) => S.action_high[j];
  const origin = (j) => Math.min(Math.max(0, low(j)), high(j));

  function toPad(action) {   // control -> svg coordinates: [low, high] -> [-1, 1], y up
    const p = [0, 0];
    for (let j = 0; j < Math.min(2, dim()); j++) {
      const span = high(j) - low(j);
      p[j] = span > 0 ? (2 * (action[j] - low(j))) / span - 1 : 0;
    }
    return [p[0], -p[1]];
  }

  function fromPad(x, y, base) {   // svg coordinates -> control (other dims from base)
    const a = base.slice();
    const p = [x, -y];
    for (let j = 0; j < Math.min(2, dim()); j++) {
      const u = Math.min(Math.max(p[j], -1), 1);
      a[j] = low(j) + ((u + 1) / 2) * (high(j) - low(j));
    }
    return a.map(round);
  }

  const round = (v) => Math.round(v * 1e4) / 1e4;
  const clamp = (a) => a.map((v, j) => round(Math.min(Math.max(v, low(j)), high(j))));
  const fmt = (a) => (a ? a.map((v) => (v >= 0 ? " " : "") + v.toFixed(3)).join("  ") : "—");

  function setArrow(id, action) {
    const el = $(id);
    if (!action) { el.classList.add("hidden"); return; }
    const [ox, oy] = toPad(S.action_low.map((_, j) => origin(j)));
    const [x, y] = toPad(action);
    el.classList.remove("hidden");
    el.setAttribute("x1", ox); el.setAttribute("y1", oy);
    el.setAttribute("x2", x); el.setAttribute("y2", y);
  }

  // ------------------------------------------------------------------ drawing
  function shownCorrection() {
    if (stickDraft) return stickDraft;
    if (draft) return draft;
    const d = current && decisions.get(current.row);
    return d && d.decision === "correct" ? d.action : null;
  }

  function drawControls() {
    if (!current) return;
    setArrow("arrow-demo", current.demonstrated);
    setArrow("arrow-policy", current.policy);
    const fix = shownCorrection();
    setArrow("arrow-fix", fix);
    const handle = $("handle");
    if (fix) {
      const [x, y] = toPad(fix);
      handle.setAttribute("cx", x); handle.setAttribute("cy", y);
      handle.classList.remove("hidden");
    } else handle.classList.add("hidden");
    $("val-demo").textContent = fmt(current.demonstrated);
    $("val-policy").textContent = current.policy ? fmt(current.policy) : "— (not scored)";
    fixInputs.forEach((input, j) => {
      if (document.activeElement !== input) input.value = fix ? fix[j].toFixed(3) : "";
      input.placeholder = current.demonstrated ? current.demonstrated[j].toFixed(3) : "";
    });
    const d = decisions.get(current.row);
    const badge = $("frame-decision");
    const kind = d ? d.decision : "none";
    badge.className = `badge ${kind}`;
    badge.textContent = { correct: "corrected", remove: "removed", keep: "kept as is", none: "not reviewed" }[kind];
    for (const t of document.querySelectorAll(".thumb")) {
      const dd = decisions.get(Number(t.dataset.row));
      t.classList.remove("correct", "remove", "keep");
      if (dd) t.classList.add(dd.decision);
    }
  }

  function drawProgress() {
    const n = S ? S.n_flagged : 0;
    $("progress-text").textContent = `${reviewed} of ${n} reviewed`;
    $("progress-fill").style.width = n ? `${(100 * reviewed) / n}%` : "0";
  }

  function drawFacts() {
    const f = current;
    const rows = [
      ["episode", `${f.episode}${f.meta.operator ? ` (${f.meta.operator})` : ""}`],
      ["frame", `${f.frame} of ${f.episode_length}`],
      ["rank", f.rank === null ? "not flagged" : `${f.rank + 1} of ${S.n_flagged}`],
      ["score", f.score === null ? "—" : f.score.toFixed(4)],
      ["cv error", f.cv_error === null ? "—" : f.cv_error.toFixed(4)],
      ["fold", f.fold === null ? "—" : String(f.fold)],
      ["row", String(f.row)],
    ];
    const dl = $("facts");
    dl.replaceChildren();
    for (const [k, v] of rows) {
      const dt = document.createElement("dt"); dt.textContent = k;
      const dd = document.createElement("dd"); dd.textContent = v;
      dl.append(dt, dd);
    }
  }

  function drawStrip() {
    const strip = $("strip");
    strip.replaceChildren();
    for (const n of current.neighbours) {
      const div = document.createElement("div");
      div.className = "thumb" + (n.flagged ? " flagged" : "") + (n.row === current.row ? " current" : "");
      div.dataset.row = n.row;
      const img = document.createElement("img");
      img.src = `/api/frames/${n.row}/image.png`;
      img.alt = `frame ${n.frame}`;
      img.loading = "lazy";
      const label = document.createElement("span");
      label.textContent = `t ${n.frame}`;
      div.append(img, label);
      div.addEventListener("click", () => goto(n.row));
      strip.append(div);
    }
  }

  // ------------------------------------------------------------------ the list (virtual)
  let listQueued = false;
  function drawList() {
    if (listQueued) return;
    listQueued = true;
    requestAnimationFrame(() => {
      listQueued = false;
      const scroll = $("list-scroll");
      const inner = $("list-inner");
      inner.style.height = `${order.row.length * ROW_H}px`;
      const first = Math.max(0, Math.floor(scroll.scrollTop / ROW_H) - 5);
      const last = Math.min(order.row.length, first + Math.ceil(scroll.clientHeight / ROW_H) + 10);
      const items = [];
      for (let i = first; i < last; i++) {
        const row = order.row[i];
        const d = decisions.get(row);
        const div = document.createElement("div");
        div.className = "item" + (d ? ` ${d.decision}` : "") + (current && current.row === row ? " current" : "");
        div.style.top = `${i * ROW_H}px`;
        div.dataset.row = row;
        const rank = document.createElement("span"); rank.className = "rank"; rank.textContent = `${i + 1}`;
        const where = document.createElement("span"); where.className = "where";
        where.textContent = `ep ${order.episode[i]} · t ${order.frame[i]}`;
        const score = document.createElement("span"); score.className = "score";
        score.textContent = order.score[i] === null ? "—" : order.score[i].toFixed(3);
        const st = document.createElement("span"); st.className = "st";
        st.textContent = d ? { correct: "✓", remove: "✗", keep: "=" }[d.decision] : "·";
        div.append(rank, where, score, st);
        items.push(div);
      }
      inner.replaceChildren(...items);
    });
  }

  function scrollListTo(row) {
    const i = rankOf.get(row);
    if (i === undefined) return;
    const scroll = $("list-scroll");
    const top = i * ROW_H;
    if (top < scroll.scrollTop || top > scroll.scrollTop + scroll.clientHeight - ROW_H) {
      scroll.scrollTop = Math.max(0, top - scroll.clientHeight / 2);
    }
  }

  // ------------------------------------------------------------------ navigation
  async function goto(row) {   // show a frame; false when it cannot be shown
    if (frameRequest) frameRequest.abort();
    frameRequest = new AbortController();
    let frame;
    try {
      frame = await api(`/api/frames/${row}`, { signal: frameRequest.signal });
    } catch (e) {
      if (e.name !== "AbortError") setStatus(`cannot show frame ${row}: ${e.message}`, "error");
      return false;
    }
    current = frame;
    draft = null;
    stickDraft = null;
    if (!pending.has(row) && inflight !== row) {
      if (frame.correction) decisions.set(row, { decision: frame.correction.decision, action: frame.correction.action });
      else decisions.delete(row);
    }
    const img = $("frame-img");
    const loaded = new Promise((resolve) => { img.onload = img.onerror = resolve; });
    img.src = `/api/frames/${row}/image.png`;
    $("path-img").src = `/api/episodes/${frame.episode}/path.png?mark=${frame.frame}`;
    $("path-caption").textContent =
      `episode ${frame.episode}: path (${S.path_source}), flagged frames circled, this frame red`;
    $("frame-title").textContent = `episode ${frame.episode} · frame ${frame.frame}` +
      (frame.rank === null ? " · not flagged" : ` · #${frame.rank + 1} of ${S.n_flagged}`);
    drawFacts();
    drawStrip();
    drawControls();
    drawList();
    scrollListTo(row);
    history.replaceState(null, "", `${location.pathname}${location.search}#row=${row}`);
    prefetch(row);
    await loaded;
    return true;
  }

  function prefetch(row) {
    const i = rankOf.get(row);
    if (i !== undefined && i + 1 < order.row.length) new Image().src = `/api/frames/${order.row[i + 1]}/image.png`;
  }

  function step(delta) {
    if (!current) return;
    const i = rankOf.get(current.row);
    if (i === undefined) {
      if (order.row.length) goto(order.row[0]);
      return;
    }
    const j = i + delta;
    if (j >= 0 && j < order.row.length) goto(order.row[j]);
  }

  function nextUnreviewed() {
    const n = order.row.length;
    if (!n) return;
    const i = current && rankOf.has(current.row) ? rankOf.get(current.row) : -1;
    for (let k = 1; k <= n; k++) {
      const row = order.row[(i + k) % n];
      if (!decisions.has(row)) { goto(row); return; }
    }
    setStatus(`all ${n} flagged frames reviewed`);
  }

  async function jumpToEpisode(episode) {
    try {
      const ep = await api(`/api/episodes/${episode}`);
      const frame = ep.flagged_frames.length ? ep.flagged_frames[0] : 0;
      await goto(ep.start_row + frame);
    } catch (e) {
      setStatus(e.message, "error");
    }
  }

  // ------------------------------------------------------------------ writing
  function change(decision, action, t0, { groupable = false } = {}) {
    if (!current) return;
    const row = current.row;
    const before = decisions.get(row) || null;
    const top = undoStack[undoStack.length - 1];
    if (!(groupable && top && top.row === row && top.groupable)) {
      undoStack.push({ row, episode: current.episode, frame: current.frame, before, groupable });
    }
    write(row, current.episode, current.frame, decision, action, t0);
  }

  function write(row, episode, frame, decision, action, t0) {
    if (decision === null) decisions.delete(row);
    else decisions.set(row, { decision, action });
    const body = decision === null ? null : { episode, frame, decision, action };
    pending.set(row, { episode, frame, body, t0 });
    drawControls();
    drawList();
    pump();
  }

  async function pump() {
    if (inflight !== null || pending.size === 0) return;
    const [row, item] = pending.entries().next().value;
    pending.delete(row);
    inflight = row;
    setStatus("saving…", "saving");
    try {
      const res = item.body === null
        ? await api(`/api/corrections/${item.episode}/${item.frame}`, { method: "DELETE", write: true })
        : await api("/api/corrections", { method: "POST", body: item.body, write: true });
      reviewed = res.reviewed;
      ackedAt.set(row, res.journal_id);
      stats.saves += 1;
      stats.latencies.push(performance.now() - item.t0);
      stats.lastSaved = { row, decision: item.body ? item.body.decision : "undo", journal: res.journal_id };
      const what = item.body ? { correct: "correction", remove: "removal", keep: "keep" }[item.body.decision] : "undo";
      setStatus(`saved ${what} · ep ${item.episode} t ${item.frame}`);
    } catch (e) {
      stats.errors.push(e.message);
      setStatus(`not saved: ${e.message}`, "error");
      await refreshDecision(row);
    } finally {
      inflight = null;
      drawProgress();
      drawList();
      if (pending.size) pump();
    }
  }

  async function refreshDecision(row) {
    try {
      const f = await api(`/api/frames/${row}`);
      if (f.correction) decisions.set(row, { decision: f.correction.decision, action: f.correction.action });
      else decisions.delete(row);
      if (current && current.row === row) { draft = null; drawControls(); }
    } catch (_) { /* leave as is */ }
  }

  function baseAction() {
    const d = decisions.get(current.row);
    if (draft) return draft;
    if (d && d.decision === "correct") return d.action;
    return current.demonstrated || S.action_low.map((_, j) => origin(j));
  }

  function nudge(j, sign, fine, t0) {
    if (!current || j >= dim()) return;
    const a = baseAction().slice();
    a[j] += sign * (fine ? FINE_STEP : STEP) * (high(j) - low(j));
    draft = null;
    change("correct", clamp(a), t0, { groupable: true });
  }

  function decide(decision, t0) {
    if (!current) return;
    draft = null;
    change(decision, null, t0);
    setTimeout(nextUnreviewed, 120);
  }

  function usePolicy(t0) {
    if (!current || !current.policy) { setStatus("no policy control for this frame", "error"); return; }
    draft = null;
    change("correct", clamp(current.policy), t0);
  }

  function undo(t0) {
    const entry = undoStack.pop();
    if (!entry) { setStatus("nothing to undo"); return; }
    const b = entry.before;
    write(entry.row, entry.episode, entry.frame, b ? b.decision : null, b ? b.action : null, t0);
    if (!current || current.row !== entry.row) goto(entry.row);
    else { draft = null; drawControls(); }
  }

  // ------------------------------------------------------------------ pointer (drag)
  function svgPoint(ev) {
    const svg = $("pad");
    const pt = svg.createSVGPoint();
    pt.x = ev.clientX; pt.y = ev.clientY;
    return pt.matrixTransform(svg.getScreenCTM().inverse());
  }

  function bindPointer() {
    const svg = $("pad");
    svg.addEventListener("pointerdown", (ev) => {
      if (!current || ev.button !== 0) return;
      dragging = true;
      svg.setPointerCapture(ev.pointerId);
      const p = svgPoint(ev);
      draft = fromPad(p.x, p.y, baseAction());
      drawControls();
      ev.preventDefault();
    });
    svg.addEventListener("pointermove", (ev) => {
      if (!dragging) return;
      const p = svgPoint(ev);
      draft = fromPad(p.x, p.y, baseAction());
      drawControls();
    });
    const end = (ev) => {
      if (!dragging) return;
      dragging = false;
      const p = svgPoint(ev);
      const action = clamp(fromPad(p.x, p.y, baseAction()));
      draft = null;
      change("correct", action, ev.timeStamp || performance.now());
    };
    svg.addEventListener("pointerup", end);
    svg.addEventListener("pointercancel", () => { dragging = false; draft = null; drawControls(); });
  }

  // ------------------------------------------------------------------ keyboard
  function bindKeys() {
    document.addEventListener("keydown", (ev) => {
      if (ev.target instanceof HTMLInputElement) {
        if (ev.key === "Escape") ev.target.blur();
        return;
      }
      if (ev.target instanceof HTMLButtonElement && (ev.key === "Enter" || ev.key === " ")) return;
      const t0 = ev.timeStamp || performance.now();
      const k = ev.key;
      const fine = ev.shiftKey;
      let handled = true;
      if (k === "ArrowRight") nudge(0, +1, fine, t0);
      else if (k === "ArrowLeft") nudge(0, -1, fine, t0);
      else if (k === "ArrowUp") nudge(1, +1, fine, t0);
      else if (k === "ArrowDown") nudge(1, -1, fine, t0);
      else if ((k === "z" || k === "Z") && (ev.ctrlKey || ev.metaKey)) undo(t0);
      else if (ev.ctrlKey || ev.metaKey || ev.altKey) handled = false;
      else if (k === "r" || k === "R") decide("remove", t0);
      else if (k === "k" || k === "K") decide("keep", t0);
      else if (k === "p" || k === "P") usePolicy(t0);
      else if (k === "u" || k === "U") undo(t0);
      else if (k === "Enter") nextUnreviewed();
      else if (k === "n" || k === "N" || k === "PageDown") step(+1);
      else if (k === "b" || k === "B" || k === "PageUp") step(-1);
      else if (k === "g" || k === "G") { $("jump-episode").focus(); $("jump-episode").select(); }
      else handled = false;
      if (handled) ev.preventDefault();
    });
  }

  // ------------------------------------------------------------------ gamepad (Gamepad API)
  let padIndex = null;
  let lastButtons = [];
  function bindGamepad() {
    window.addEventListener("gamepadconnected", (ev) => {
      padIndex = ev.gamepad.index;
      const el = $("gamepad-status");
      el.hidden = false;
      el.textContent = `gamepad: ${ev.gamepad.id} (hold the left stick, press A to save)`;
      lastButtons = [];
      requestAnimationFrame(pollGamepad);
    });
    window.addEventListener("gamepaddisconnected", (ev) => {
      if (ev.gamepad.index === padIndex) { padIndex = null; $("gamepad-status").hidden = true; }
    });
  }

  function pollGamepad() {
    if (padIndex === null) return;
    const gp = (navigator.getGamepads ? navigator.getGamepads() : [])[padIndex];
    if (gp && current) {
      const ax = gp.axes[0] || 0;
      const ay = dim() > 1 ? gp.axes[1] || 0 : 0;
      const held = JSON.stringify(stickDraft);
      if (Math.hypot(ax, ay) > DEAD_ZONE) {
        // stick position = control, as the operators demonstrated: full deflection = the bound
        const a = baseAction().slice();
        const axes = [ax, -ay];
        for (let j = 0; j < Math.min(2, dim()); j++) {
          const o = origin(j);
          a[j] = axes[j] >= 0 ? o + axes[j] * (high(j) - o) : o + axes[j] * (o - low(j));
        }
        stickDraft = clamp(a);
      } else stickDraft = null;
      if (JSON.stringify(stickDraft) !== held) drawControls();
      const pressed = gp.buttons.map((b) => (typeof b === "object" ? b.pressed : b > 0.5));
      const edge = (i) => pressed[i] && !lastButtons[i];
      const t0 = performance.now();
      if (edge(0) && stickDraft) { draft = null; change("correct", stickDraft, t0); }
      if (edge(1)) decide("remove", t0);
      if (edge(2)) decide("keep", t0);
      if (edge(3)) undo(t0);
      if (edge(4)) step(-1);
      if (edge(5)) step(+1);
      lastButtons = pressed;
    }
    requestAnimationFrame(pollGamepad);
  }

  // ------------------------------------------------------------------ other tabs
  async function poll() {
    try {
      const res = await api(`/api/changes?since=${journalId}`);
      let touched = false;
      for (const c of res.changes) {
        if (pending.has(c.row) || inflight === c.row) continue;   // ours is newer
        if (c.id < (ackedAt.get(c.row) || 0)) continue;            // older than ours
        if (c.decision === "undo") decisions.delete(c.row);
        else decisions.set(c.row, { decision: c.decision, action: c.action });
        touched = true;
      }
      journalId = Math.max(journalId, res.journal_id);
      if (inflight === null && pending.size === 0) reviewed = res.reviewed;
      if (touched) { drawList(); if (!dragging) drawControls(); }
      drawProgress();
    } catch (_) { /* server gone: keep trying */ }
    setTimeout(poll, POLL_MS);
  }

  // ------------------------------------------------------------------ start
  function bindControls() {
    for (const b of document.querySelectorAll("button")) {
      b.addEventListener("mousedown", (ev) => ev.preventDefault());   // keys stay with the page
    }
    $("btn-prev").addEventListener("click", () => step(-1));
    $("btn-next").addEventListener("click", () => nextUnreviewed());
    $("btn-keep").addEventListener("click", (ev) => decide("keep", ev.timeStamp));
    $("btn-remove").addEventListener("click", (ev) => decide("remove", ev.timeStamp));
    $("btn-policy").addEventListener("click", (ev) => usePolicy(ev.timeStamp));
    $("btn-undo").addEventListener("click", (ev) => undo(ev.timeStamp));
    $("jump").addEventListener("submit", (ev) => {
      ev.preventDefault();
      const v = $("jump-episode").value.trim();
      if (/^\d+$/.test(v)) { $("jump-episode").blur(); jumpToEpisode(Number(v)); }
      else setStatus("type an episode number", "error");
    });
    $("list-scroll").addEventListener("scroll", drawList, { passive: true });
    $("list-inner").addEventListener("click", (ev) => {
      const item = ev.target.closest(".item");
      if (item) goto(Number(item.dataset.row));
    });
    window.addEventListener("resize", drawList);
  }

  function buildFixInputs() {
    const cell = $("val-fix");
    cell.replaceChildren();
    S.action_names.forEach((name, j) => {
      const input = document.createElement("input");
      input.type = "number";
      input.step = String(FINE_STEP * (high(j) - low(j)));
      input.min = String(low(j));
      input.max = String(high(j));
      input.title = `corrected ${name} (Enter to save)`;
      input.setAttribute("aria-label", `corrected ${name}`);
      input.addEventListener("keydown", (ev) => {
        if (ev.key !== "Enter" || !current) return;
        ev.preventDefault();
        const a = baseAction().slice();
        const v = Number(input.value);
        if (input.value.trim() === "" || !Number.isFinite(v)) { setStatus("type a number", "error"); return; }
        a[j] = v;
        change("correct", clamp(a), ev.timeStamp);
        input.blur();
      });
      fixInputs.push(input);
      cell.append(input);
    });
  }

  function addPage(page) {
    for (const key of ["row", "episode", "frame", "score"]) {
      for (const v of page[key]) order[key].push(v);
    }
    for (let i = page.offset; i < page.offset + page.row.length; i++) rankOf.set(order.row[i], i);
  }

  async function start() {
    bindControls();
    bindPointer();
    bindKeys();
    bindGamepad();
    if (!TOKEN) setStatus("no token in the URL: open the link `demosift review` printed", "error");
    S = await api("/api/session");
    $("title").textContent = `· ${S.title}`;
    $("label-x").textContent = S.action_names[0] || "";
    $("label-y").textContent = S.action_dim > 1 ? S.action_names[1] : "";
    journalId = S.journal_id;
    reviewed = S.reviewed;
    buildFixInputs();
    drawProgress();
    const [first, snapshot] = await Promise.all([
      api(`/api/flagged?offset=0&limit=${PAGE}`),
      api("/api/corrections"),
    ]);
    addPage(first);
    snapshot.row.forEach((row, i) => decisions.set(row, { decision: snapshot.decision[i], action: snapshot.action[i] }));
    journalId = Math.max(journalId, snapshot.journal_id);
    const hash = /#row=(\d+)/.exec(location.hash);
    const shown = (hash ? goto(Number(hash[1])) : Promise.resolve(false))   // reload: same frame
      .then((ok) => (ok || S.resume_row === null ? ok : goto(S.resume_row)))   // else resume
      .then(() => { stats.firstFrameMs = performance.now(); });
    drawList();
    for (let offset = PAGE; offset < first.total; offset += PAGE) {
      addPage(await api(`/api/flagged?offset=${offset}&limit=${PAGE}`));
      drawList();
    }
    await shown;
    if (current) scrollListTo(current.row);
    if (!order.row.length) setStatus("no flagged frames to review");
    stats.ready = true;
    stats.readyMs = performance.now();
    setTimeout(poll, POLL_MS);
  }

  start().catch((e) => {
    setStatus(`cannot start: ${e.message}`, "error");
    stats.errors.push(e.message);
  });
})();
