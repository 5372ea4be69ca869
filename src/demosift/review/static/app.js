// demosift review: the expert's page. No build step, no dependencies.
//
// State lives on the server (SQLite). This page keeps a copy of the review queue and of the
// decisions. A decision is shown as saved only once the server has answered that it is stored;
// until then it is listed under "not saved yet", kept in this browser (localStorage, keyed by
// the corrections database) and sent again with growing pauses, each write carrying its own
// request id so a write whose answer was lost is not made twice. The page polls the journal so
// several tabs see each other's work, and it notices a server that went away or restarted.
"use strict";

(() => {
  const params = new URLSearchParams(location.search);
  const TOKEN = params.get("token") || "";
  const CLIENT = sessionStorage.getItem("review-client") || `tab-${Math.random().toString(36).slice(2, 10)}`;
  sessionStorage.setItem("review-client", CLIENT);
  const PAGE = 500;
  const POLL_MS = 2000;
  const POLL_DOWN_MS = 500;
  const ROW_H = 24;
  const DEAD_ZONE = 0.15;
  const STEP = 0.05;        // an arrow key moves the control by 5% of its range
  const FINE_STEP = 0.01;   // with Shift, 1%
  const BATCH = 100;        // most decisions sent in one request
  const RETRY_MIN_MS = 250; // first pause before sending again; doubles up to RETRY_MAX_MS
  const RETRY_MAX_MS = 8000;
  const WRITE_TIMEOUT_MS = 10000;
  const ORPHAN_MS = 120000; // another tab's kept decisions are taken over after this silence
  const KEEP_PREFIX = "demosift-review:";
  const FRAME_CACHE = 200;

  const $ = (id) => document.getElementById(id);
  // what tests and measurements read: readiness, timings, save counts
  const stats = (window.__review = {
    ready: false, readyMs: null, firstFrameMs: null, latencies: [], saves: 0, errors: [],
    transient: [], replayed: 0, notes: [],
    idle: () => inflight === null && [...unsaved.values()].every((u) => u.refused),
    currentRow: () => (current ? current.row : null),
    decisionOf: (row) => decisions.get(row) || null,
    unsavedRows: () => [...unsaved.keys()].sort((a, b) => a - b),
    serverUp: () => serverUp,
    cached: (row) => frameCache.has(row),
  });

  // ------------------------------------------------------------------ state
  let S = null;                 // /api/session
  const Q = { kind: [], episode: [], start_row: [], stop_row: [], start: [], stop: [], score: [] };
  const itemOfRow = new Map();  // row -> queue item
  const decisions = new Map();  // row -> {decision, action}: what the page shows (saved or not)
  const unsaved = new Map();    // row -> the latest write not yet confirmed (see queueWrite)
  let inflight = null;          // Map row -> request id of the batch being sent
  let retryTimer = null;
  let retryAt = 0;
  let backoff = 0;
  let journalId = 0;
  let reviewed = 0;
  let reviewedSegments = 0;
  let current = null;           // /api/frames/<row> of the frame shown
  let draft = null;             // corrected control being set (array), or null
  let stickDraft = null;        // control held on the gamepad stick, or null
  let dragging = false;
  const undoStack = [];         // {rows: [{row, episode, frame, before}], groupable}
  const ackedAt = new Map();    // row -> journal id when this tab's last write to it was saved
  let frameRequest = null;
  const frameCache = new Map(); // row -> frame JSON, so the page can move on while offline
  const fixInputs = [];         // one number box per action dimension (exact entry)
  let serverUp = true;
  let downSince = null;
  let downReason = "";
  let instance = null;          // the server process seen last (it changes on a restart)
  let otherStore = false;       // the server now serves another corrections database
  let ridCounter = 0;

  // ------------------------------------------------------------------ http
  async function api(path, opts = {}) {
    const headers = { ...(opts.headers || {}) };
    if (opts.write) {
      headers["X-Review-Token"] = TOKEN;
      headers["X-Review-Client"] = CLIENT;
    }
    if (opts.body !== undefined) headers["Content-Type"] = "application/json";
    let signal = opts.signal;
    let timer = null;
    if (opts.timeout) {
      const ctl = new AbortController();
      if (signal) signal.addEventListener("abort", () => ctl.abort());
      timer = setTimeout(() => ctl.abort(), opts.timeout);
      signal = ctl.signal;
    }
    let res;
    try {
      res = await fetch(path, {
        method: opts.method || "GET",
        headers,
        body: opts.body === undefined ? undefined : JSON.stringify(opts.body),
        signal,
      });
    } catch (e) {
      if (e.name === "AbortError" && opts.signal && opts.signal.aborted) throw e;
      const err = new Error(e.name === "AbortError" ? "the server did not answer in time" : "the server is not reachable");
      err.network = true;
      throw err;
    } finally {
      if (timer) clearTimeout(timer);
    }
    let doc = null;
    try { doc = await res.json(); } catch (_) { /* not JSON */ }
    if (!res.ok) {
      const err = new Error((doc && doc.error) || `${res.status} ${res.statusText}`);
      err.status = res.status;
      if (doc && Number.isInteger(doc.item)) err.item = doc.item;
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
  const WORD = { correct: "corrected", remove: "removed", keep: "kept as is", none: "not reviewed" };
  const MARK = { correct: "✓", remove: "✗", keep: "=" };
  const clock = (t) => new Date(t).toLocaleTimeString([], { hour12: false });

  function setArrow(id, action) {
    const el = $(id);
    if (!action) { el.classList.add("hidden"); return; }
    const [ox, oy] = toPad(S.action_low.map((_, j) => origin(j)));
    const [x, y] = toPad(action);
    el.classList.remove("hidden");
    el.setAttribute("x1", ox); el.setAttribute("y1", oy);
    el.setAttribute("x2", x); el.setAttribute("y2", y);
  }

  // ------------------------------------------------------------------ the queue
  const nItems = () => Q.kind.length;
  // a segment or a whole episode (flagged by --episode-scores): decided together
  const isRun = (kind) => kind === "segment" || kind === "episode";
  const KIND_WORD = { segment: "segment", episode: "whole episode" };
  const isSegment = (i) => isRun(Q.kind[i]);
  const itemRows = (i) => {
    const rows = [];
    for (let r = Q.start_row[i]; r < Q.stop_row[i]; r++) rows.push(r);
    return rows;
  };
  const itemDone = (i) => itemRows(i).every((r) => decisions.has(r));
  const itemUnsaved = (i) => itemRows(i).some((r) => unsaved.has(r));
  const currentItem = () => (current && itemOfRow.has(current.row) ? itemOfRow.get(current.row) : null);
  const hasSegments = () => S && S.n_segments > 0;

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
    const u = unsaved.get(current.row);
    const badge = $("frame-decision");
    const kind = d ? d.decision : "none";
    if (u && u.refused) {
      badge.className = "badge refused";
      badge.textContent = `${WORD[u.decision || "none"]} · refused by the server`;
    } else if (u) {
      badge.className = `badge unsaved ${kind}`;
      badge.textContent = `${WORD[kind]} · not saved yet`;
    } else {
      badge.className = `badge ${kind}`;
      badge.textContent = WORD[kind];
    }
    for (const t of document.querySelectorAll(".thumb")) {
      const row = Number(t.dataset.row);
      const dd = decisions.get(row);
      t.classList.remove("correct", "remove", "keep", "unsaved");
      if (dd) t.classList.add(dd.decision);
      if (unsaved.has(row)) t.classList.add("unsaved");
      const mark = t.querySelector(".mark");
      if (mark) mark.textContent = dd ? MARK[dd.decision] + (unsaved.has(row) ? "…" : "") : "";
    }
  }

  function drawProgress() {
    const n = S ? S.n_flagged : 0;
    const waiting = [...unsaved.values()].filter((u) => !u.refused).length;
    let text = hasSegments()
      ? `${reviewed} of ${n} frames · ${reviewedSegments} of ${S.n_segments} segments reviewed`
      : `${reviewed} of ${n} reviewed`;
    if (waiting) text += ` (+${waiting} not saved)`;
    $("progress-text").textContent = text;
    $("progress-fill").style.width = n ? `${(100 * reviewed) / n}%` : "0";
  }

  function drawFacts() {
    const f = current;
    const item = f.item;
    const rows = [
      ["episode", `${f.episode}${f.meta.operator ? ` (${f.meta.operator})` : ""}`],
      ["frame", `${f.frame} of ${f.episode_length}`],
    ];
    if (item && isRun(item.kind)) {
      const word = KIND_WORD[item.kind];
      rows.push([word, `frames ${item.start}–${item.stop - 1} (${item.stop - item.start})`]);
      rows.push([`${word} score`, item.score === null ? "—" : item.score.toFixed(4)]);
      if (item.kind === "episode") {
        rows.push(["flagged by", item.flagged_by || "—"]);
        rows.push(["p-value", item.p_value == null ? "—" : item.p_value.toExponential(2)]);
      }
    }
    rows.push(
      ["queue", item ? `#${item.index + 1} of ${nItems()}` : "not flagged"],
      ["score", f.score === null ? "—" : f.score.toFixed(4)],
      ["cv error", f.cv_error === null ? "—" : f.cv_error.toFixed(4)],
      ["fold", f.fold === null ? "—" : String(f.fold)],
      ["row", String(f.row)],
    );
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
    const seg = current.item && isRun(current.item.kind);
    strip.classList.toggle("segment", Boolean(seg));
    for (const n of current.neighbours) {
      const div = document.createElement("div");
      div.className = "thumb" + (n.flagged ? " flagged" : "") + (n.row === current.row ? " current" : "") +
        (seg && n.in_item ? " in-item" : "") + (seg && !n.in_item ? " context" : "");
      div.dataset.row = n.row;
      const img = document.createElement("img");
      watch(img);
      img.src = `/api/frames/${n.row}/image.png`;
      img.alt = "";
      img.title = `frame ${n.frame}`;
      img.loading = "lazy";
      const label = document.createElement("span");
      label.textContent = `t ${n.frame}`;
      const mark = document.createElement("span");
      mark.className = "mark";
      div.append(img, label, mark);
      div.addEventListener("click", () => goto(n.row));
      strip.append(div);
    }
    $("segment-buttons").hidden = !seg;
    $("frame-only").hidden = !seg;
    $("btn-policy").textContent = seg ? "policy (⇧P)" : "use policy (P)";
    $("btn-keep").textContent = seg ? "keep (⇧K)" : "keep as is (K)";
    $("btn-remove").textContent = seg ? "remove (⇧R)" : "remove (R)";
    if (seg) {
      const it = current.item;
      $("segment-title").textContent = it.kind === "episode"
        ? `whole episode ${it.episode}, flagged by the ${it.flagged_by} report (${it.stop - it.start} frames, p ${it.p_value == null ? "—" : it.p_value.toExponential(2)})`
        : `segment: frames ${it.start}–${it.stop - 1} of episode ${it.episode} (${it.stop - it.start} frames, score ${it.score === null ? "—" : it.score.toFixed(3)})`;
    }
  }

  function drawUnsaved() {
    const panel = $("unsaved-panel");
    const list = $("unsaved-list");
    const entries = [...unsaved.values()].sort((a, b) => a.row - b.row);
    panel.hidden = entries.length === 0;
    $("unsaved-count").textContent = String(entries.length);
    const items = entries.slice(0, 200).map((u) => {
      const li = document.createElement("li");
      li.dataset.row = u.row;
      li.className = u.refused ? "refused" : "";
      const where = document.createElement("a");
      where.href = `#row=${u.row}`;
      where.textContent = `ep ${u.episode} · t ${u.frame}`;
      where.addEventListener("click", (ev) => { ev.preventDefault(); goto(u.row); });
      const what = document.createElement("span");
      what.className = "what";
      what.textContent = u.decision === null ? "undo" : WORD[u.decision];
      const why = document.createElement("span");
      why.className = "why";
      if (u.refused) why.textContent = `refused: ${u.refused}`;
      else if (inflight && inflight.get(u.row) === u.rid) why.textContent = "sending…";
      else if (u.error) {
        const wait = Math.max(0, Math.ceil((retryAt - Date.now()) / 1000));
        why.textContent = `${u.error}; ${retryTimer ? `retry in ${wait} s` : "retrying"}`;
      } else why.textContent = "waiting";
      li.append(where, what, why);
      if (u.refused) {
        const drop = document.createElement("button");
        drop.textContent = "dismiss";
        drop.title = "forget this decision (it was not saved)";
        drop.addEventListener("click", () => { unsaved.delete(u.row); keep(); refreshDecision(u.row); drawAll(); });
        li.append(drop);
      }
      return li;
    });
    if (entries.length > 200) {
      const li = document.createElement("li");
      li.textContent = `and ${entries.length - 200} more`;
      items.push(li);
    }
    list.replaceChildren(...items);
  }

  function drawBanner() {
    const el = $("banner");
    const waiting = [...unsaved.values()].filter((u) => !u.refused).length;
    const kept = waiting ? `${waiting} decision${waiting > 1 ? "s" : ""} not saved yet, kept in this browser` : "no decision waiting";
    let text = "";
    let kind = "";
    if (otherStore) {
      text = "The server now serves another corrections database than this page was opened on. " +
        `Nothing more is sent from this page (${kept}); open the URL \`demosift review\` printed.`;
      kind = "error";
    } else if (!serverUp) {
      text = `The server is not answering (since ${clock(downSince)}: ${downReason}). ` +
        `Keep reviewing: ${kept}; they are sent when it is back.`;
      kind = "error";
    } else if (el.dataset.note && Number(el.dataset.until) > Date.now()) {
      text = el.dataset.note;
      kind = "ok";
    }
    el.hidden = !text;
    el.textContent = text;
    el.className = kind;
  }

  function note(text, ms = 8000) {
    stats.notes.push(text);
    const el = $("banner");
    el.dataset.note = text;
    el.dataset.until = String(Date.now() + ms);
    drawBanner();
    setTimeout(drawBanner, ms + 50);
  }

  function drawAll() {
    drawControls();
    drawList();
    drawProgress();
    drawUnsaved();
    drawBanner();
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
      inner.style.height = `${nItems() * ROW_H}px`;
      const first = Math.max(0, Math.floor(scroll.scrollTop / ROW_H) - 5);
      const last = Math.min(nItems(), first + Math.ceil(scroll.clientHeight / ROW_H) + 10);
      const cur = currentItem();
      const items = [];
      for (let i = first; i < last; i++) {
        const row = Q.start_row[i];
        const div = document.createElement("div");
        const seg = isSegment(i);
        const rows = seg ? itemRows(i) : [row];
        const decided = rows.filter((r) => decisions.has(r));
        const d = seg ? null : decisions.get(row);
        const waiting = rows.some((r) => unsaved.has(r));
        let state = "";
        if (seg) state = decided.length === rows.length ? " done" : decided.length ? " partial" : "";
        else if (d) state = ` ${d.decision}`;
        div.className = "item" + (seg ? " segment" : "") + state + (waiting ? " unsaved" : "") + (cur === i ? " current" : "");
        div.style.top = `${i * ROW_H}px`;
        div.dataset.row = row;
        div.dataset.item = i;
        const rank = document.createElement("span"); rank.className = "rank"; rank.textContent = `${i + 1}`;
        const where = document.createElement("span"); where.className = "where";
        where.textContent = seg
          ? `ep ${Q.episode[i]} · ${Q.kind[i] === "episode" ? "whole" : `t ${Q.start[i]}–${Q.stop[i] - 1}`}`
          : `ep ${Q.episode[i]} · t ${Q.start[i]}`;
        const score = document.createElement("span"); score.className = "score";
        score.textContent = Q.score[i] === null ? "—" : Q.score[i].toFixed(3);
        const st = document.createElement("span"); st.className = "st";
        if (seg) st.textContent = `${decided.length}/${rows.length}`;
        else st.textContent = d ? MARK[d.decision] : "·";
        if (waiting) st.textContent += "…";
        st.title = waiting ? "not saved yet" : "";
        div.append(rank, where, score, st);
        items.push(div);
      }
      inner.replaceChildren(...items);
    });
  }

  function scrollListTo(row) {
    const i = itemOfRow.get(row);
    if (i === undefined) return;
    const scroll = $("list-scroll");
    const top = i * ROW_H;
    if (top < scroll.scrollTop || top > scroll.scrollTop + scroll.clientHeight - ROW_H) {
      scroll.scrollTop = Math.max(0, top - scroll.clientHeight / 2);
    }
  }

  // ------------------------------------------------------------------ navigation
  function remember(frame) {
    frameCache.delete(frame.row);
    frameCache.set(frame.row, frame);
    if (frameCache.size > FRAME_CACHE) frameCache.delete(frameCache.keys().next().value);
  }

  async function goto(row) {   // show a frame; false when it cannot be shown
    if (frameRequest) frameRequest.abort();
    frameRequest = new AbortController();
    let frame;
    let fresh = true;
    try {
      frame = await api(`/api/frames/${row}`, { signal: frameRequest.signal });
      remember(frame);
    } catch (e) {
      if (e.name === "AbortError") return false;
      if (e.network && frameCache.has(row)) { frame = frameCache.get(row); fresh = false; }
      else { setStatus(`cannot show frame ${row}: ${e.message}`, "error"); return false; }
    }
    current = frame;
    draft = null;
    stickDraft = null;
    if (fresh && !unsaved.has(row)) {
      if (frame.correction) decisions.set(row, { decision: frame.correction.decision, action: frame.correction.action });
      else decisions.delete(row);
    }
    const img = $("frame-img");
    const loaded = new Promise((resolve) => { img.onload = img.onerror = resolve; });
    img.src = `/api/frames/${row}/image.png`;
    $("path-img").src = `/api/episodes/${frame.episode}/path.png?mark=${frame.frame}`;
    $("path-caption").textContent =
      `episode ${frame.episode}: path (${S.path_source}), flagged frames circled, ` +
      (hasSegments() ? "segments in orange, " : "") + "this frame red";
    const item = frame.item;
    let title = `episode ${frame.episode} · frame ${frame.frame}`;
    if (!item) title += " · not flagged";
    else if (isRun(item.kind)) title += ` · ${KIND_WORD[item.kind]} t ${item.start}–${item.stop - 1} · #${item.index + 1} of ${nItems()}`;
    else title += ` · #${item.index + 1} of ${nItems()}`;
    $("frame-title").textContent = title;
    drawFacts();
    drawStrip();
    drawControls();
    drawList();
    scrollListTo(row);
    history.replaceState(null, "", `${location.pathname}${location.search}#row=${row}`);
    prefetch(frame);
    await loaded;
    return true;
  }

  function prefetch(frame) {   // the next item's first frame and the next frame of a segment
    const rows = [];
    const i = itemOfRow.get(frame.row);
    if (i !== undefined && i + 1 < nItems()) rows.push(firstUndecided(i + 1));
    if (frame.item && frame.row + 1 < frame.item.stop_row) rows.push(frame.row + 1);
    for (const r of rows) {
      new Image().src = `/api/frames/${r}/image.png`;
      if (!frameCache.has(r)) api(`/api/frames/${r}`).then(remember, () => {});
    }
  }

  function firstUndecided(i) {
    return itemRows(i).find((r) => !decisions.has(r)) ?? Q.start_row[i];
  }

  function stepItem(delta) {
    if (!current) return;
    const i = currentItem();
    if (i === null) {
      if (nItems()) goto(Q.start_row[0]);
      return;
    }
    const j = i + delta;
    if (j >= 0 && j < nItems()) goto(firstUndecided(j));
  }

  function stepFrame(delta) {   // the next / previous frame in the strip (within the episode)
    if (!current) return;
    const rows = current.neighbours.map((n) => n.row);
    const k = rows.indexOf(current.row) + delta;
    if (k >= 0 && k < rows.length) goto(rows[k]);
  }

  function nextUnreviewed() {
    const n = nItems();
    if (!n) return;
    const i = currentItem();
    if (i !== null && isSegment(i) && !itemDone(i)) { goto(firstUndecided(i)); return; }
    const from = i === null ? -1 : i;
    for (let k = 1; k <= n; k++) {
      const j = (from + k) % n;
      if (!itemDone(j)) { goto(firstUndecided(j)); return; }
    }
    setStatus(hasSegments() ? `all ${n} queue items reviewed` : `all ${n} flagged frames reviewed`);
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

  // ------------------------------------------------------------------ keeping unsaved work
  const keepKey = (client = CLIENT) => `${KEEP_PREFIX}${S.store_id}:${client}`;

  function keep(closed = false) {   // this tab's unsaved decisions, in localStorage
    if (!S) return;
    try {
      const items = [...unsaved.values()].map(({ restored, ...u }) => u);
      if (!items.length) localStorage.removeItem(keepKey());
      else localStorage.setItem(keepKey(), JSON.stringify({ beat: Date.now(), closed, items }));
    } catch (e) {
      setStatus(`cannot keep unsaved decisions in this browser: ${e.message}`, "error");
    }
  }

  function adopt(items) {   // take kept decisions over; a newer one of this tab wins
    let n = 0;
    for (const u of items) {
      const mine = unsaved.get(u.row);
      if (mine && mine.at >= u.at) continue;
      unsaved.set(u.row, { ...u, restored: true, error: u.error || "kept from before", refused: u.refused || null });
      if (u.decision === null) decisions.delete(u.row);
      else decisions.set(u.row, { decision: u.decision, action: u.action });
      n += 1;
    }
    return n;
  }

  function restoreKept(includeMine = false) {   // this tab's own (on start), closed or silent tabs' 
    let n = 0;
    const prefix = `${KEEP_PREFIX}${S.store_id}:`;
    for (let k = localStorage.length - 1; k >= 0; k--) {
      const key = localStorage.key(k);
      if (!key || !key.startsWith(prefix)) continue;
      let doc;
      try { doc = JSON.parse(localStorage.getItem(key)); } catch (_) { continue; }
      const mine = key === keepKey();
      if (mine && !includeMine) continue;
      if (!mine && !(doc.closed || Date.now() - doc.beat > ORPHAN_MS)) continue;
      n += adopt(doc.items || []);
      if (!mine) localStorage.removeItem(key);
    }
    if (n) keep();
    return n;
  }

  // ------------------------------------------------------------------ writing
  function change(decision, action, t0, { groupable = false } = {}) {
    if (!current) return;
    changeRows([{ row: current.row, episode: current.episode, frame: current.frame, decision, action }], t0, { groupable });
  }

  function changeRows(writes, t0, { groupable = false } = {}) {
    const top = undoStack[undoStack.length - 1];
    const single = writes.length === 1 ? writes[0].row : null;
    if (!(groupable && top && top.groupable && top.rows.length === 1 && top.rows[0].row === single)) {
      undoStack.push({
        rows: writes.map((w) => ({ row: w.row, episode: w.episode, frame: w.frame, before: decisions.get(w.row) || null })),
        groupable,
      });
    }
    for (const w of writes) queueWrite(w.row, w.episode, w.frame, w.decision, w.action, t0);
    drawAll();
    pump();
  }

  function queueWrite(row, episode, frame, decision, action, t0) {
    if (decision === null) decisions.delete(row);
    else decisions.set(row, { decision, action });
    ridCounter += 1;
    const rid = `${CLIENT}.${Date.now().toString(36)}.${ridCounter}`;
    unsaved.set(row, { rid, row, episode, frame, decision, action, t0, at: Date.now(), error: null, refused: null });
    keep();
  }

  function scheduleRetry() {
    if (retryTimer) return;
    backoff = Math.min(RETRY_MAX_MS, backoff ? backoff * 2 : RETRY_MIN_MS);
    const wait = backoff * (0.8 + 0.4 * Math.random());
    retryAt = Date.now() + wait;
    retryTimer = setTimeout(() => { retryTimer = null; pump(); }, wait);
  }

  function retryNow() {
    if (retryTimer) { clearTimeout(retryTimer); retryTimer = null; }
    backoff = 0;
    pump();
  }

  async function pump() {
    if (inflight !== null || retryTimer || otherStore) return;
    const batch = [...unsaved.values()].filter((u) => !u.refused).slice(0, BATCH);
    if (!batch.length) return;
    inflight = new Map(batch.map((u) => [u.row, u.rid]));
    setStatus("saving…", "saving");
    let retry = false;
    try {
      const res = await api("/api/corrections/batch", {
        method: "POST",
        write: true,
        timeout: WRITE_TIMEOUT_MS,
        body: {
          items: batch.map((u) => ({
            episode: u.episode, frame: u.frame, decision: u.decision, action: u.action, request: u.rid,
          })),
        },
      });
      markUp();
      backoff = 0;
      const now = performance.now();
      res.saved.forEach((saved, k) => {
        const u = batch[k];
        ackedAt.set(u.row, saved.journal_id);
        if (saved.replayed) stats.replayed += 1;
        if (!u.restored && typeof u.t0 === "number") stats.latencies.push(now - u.t0);
        const still = unsaved.get(u.row);
        if (still && still.rid === u.rid) unsaved.delete(u.row);
      });
      stats.saves += batch.length;
      reviewed = res.reviewed;
      reviewedSegments = res.reviewed_segments;
      const u = batch[batch.length - 1];
      const what = u.decision === null ? "undo" : { correct: "correction", remove: "removal", keep: "keep" }[u.decision];
      setStatus(batch.length === 1 ? `saved ${what} · ep ${u.episode} t ${u.frame}` : `saved ${batch.length} decisions`);
    } catch (e) {
      const refusal = e.status && e.status >= 400 && e.status < 500 && ![403, 408, 429].includes(e.status);
      if (refusal) {
        const bad = e.item !== undefined && batch[e.item] ? [batch[e.item]] : batch;
        for (const u of bad) {
          const still = unsaved.get(u.row);
          if (still && still.rid === u.rid) { still.refused = e.message; refreshDecision(u.row); }
        }
        stats.errors.push(e.message);
        const u = bad[0];
        setStatus(`not saved · ep ${u.episode} t ${u.frame}: ${e.message}`, "error");
      } else {
        retry = true;
        stats.transient.push(e.message);
        const reason = e.status === 403 ? `the server refuses this page's token (${e.message})` : e.message;
        for (const u of batch) {
          const still = unsaved.get(u.row);
          if (still) still.error = e.network ? "server unreachable" : reason;
        }
        if (e.network) markDown(e.message);
        const u = batch[0];
        setStatus(`not saved yet · ep ${u.episode} t ${u.frame}${batch.length > 1 ? ` and ${batch.length - 1} more` : ""}: ${reason}`, "error");
      }
    } finally {
      inflight = null;
      keep();
      if (retry) scheduleRetry();
      drawAll();
      if (!retry && [...unsaved.values()].some((u) => !u.refused)) pump();
    }
  }

  async function refreshDecision(row) {   // show what the server has for a frame
    try {
      const f = await api(`/api/frames/${row}`);
      if (unsaved.has(row) && !unsaved.get(row).refused) return;
      if (f.correction) decisions.set(row, { decision: f.correction.decision, action: f.correction.action });
      else decisions.delete(row);
      if (current && current.row === row) { draft = null; }
      drawAll();
    } catch (_) { /* leave as is */ }
  }

  function watch(img) {   // a picture that failed (server away) is fetched again once it is back
    img.addEventListener("error", () => img.classList.add("broken"));
    img.addEventListener("load", () => img.classList.remove("broken"));
  }

  function reloadBroken() {
    for (const img of document.querySelectorAll("img.broken")) {
      const src = img.getAttribute("src");
      img.removeAttribute("src");
      img.setAttribute("src", src);
    }
  }

  function markDown(reason) {
    if (serverUp) { serverUp = false; downSince = Date.now(); }
    downReason = reason;
    drawBanner();
  }

  function markUp() {
    if (!serverUp) {
      serverUp = true;
      const waiting = [...unsaved.values()].filter((u) => !u.refused).length;
      note(waiting ? `The server is back; sending ${waiting} kept decision${waiting > 1 ? "s" : ""}.` : "The server is back.");
      reloadBroken();
      retryNow();
    }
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

  function segmentRows() {   // the frames of the segment shown, with their controls
    if (!current || !current.item || !isRun(current.item.kind)) return null;
    return current.neighbours.filter((n) => n.in_item).map((n) => ({
      row: n.row, episode: current.episode, frame: n.frame, demonstrated: n.demonstrated, policy: n.policy,
    }));
  }

  function decide(decision, t0, { whole = true } = {}) {   // keep / remove the frame or segment
    if (!current) return;
    draft = null;
    const seg = whole ? segmentRows() : null;
    if (seg && seg.length) {
      changeRows(seg.map((r) => ({ ...r, decision, action: null })), t0);
    } else change(decision, null, t0);
    setTimeout(nextUnreviewed, 120);
  }

  function usePolicy(t0, { whole = true } = {}) {
    if (!current || !current.policy) { setStatus("no policy control for this frame", "error"); return; }
    draft = null;
    const seg = whole ? segmentRows() : null;
    if (seg && seg.length) {
      const missing = seg.filter((r) => !r.policy).length;
      const writes = seg.filter((r) => r.policy).map((r) => ({ ...r, decision: "correct", action: clamp(r.policy) }));
      changeRows(writes, t0);
      if (missing) setStatus(`${missing} frame(s) of the segment have no policy control; left as they were`, "error");
    } else change("correct", clamp(current.policy), t0);
  }

  function undo(t0) {
    const entry = undoStack.pop();
    if (!entry) { setStatus("nothing to undo"); return; }
    for (const r of entry.rows) {
      const b = r.before;
      queueWrite(r.row, r.episode, r.frame, b ? b.decision : null, b ? b.action : null, t0);
    }
    const first = entry.rows[0].row;
    if (!current || !entry.rows.some((r) => r.row === current.row)) goto(first);
    else draft = null;
    drawAll();
    pump();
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
      const whole = !ev.shiftKey;   // in a segment: R, K, P decide it all; with Shift, the frame
      let handled = true;
      if (k === "ArrowRight") nudge(0, +1, fine, t0);
      else if (k === "ArrowLeft") nudge(0, -1, fine, t0);
      else if (k === "ArrowUp") nudge(1, +1, fine, t0);
      else if (k === "ArrowDown") nudge(1, -1, fine, t0);
      else if ((k === "z" || k === "Z") && (ev.ctrlKey || ev.metaKey)) undo(t0);
      else if (ev.ctrlKey || ev.metaKey || ev.altKey) handled = false;
      else if (k === "r" || k === "R") decide("remove", t0, { whole });
      else if (k === "k" || k === "K") decide("keep", t0, { whole });
      else if (k === "p" || k === "P") usePolicy(t0, { whole });
      else if (k === "u" || k === "U") undo(t0);
      else if (k === "Enter") nextUnreviewed();
      else if (k === "n" || k === "N" || k === "PageDown") stepItem(+1);
      else if (k === "b" || k === "B" || k === "PageUp") stepItem(-1);
      else if (k === "." || k === ">") stepFrame(+1);
      else if (k === "," || k === "<") stepFrame(-1);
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
      if (edge(4)) stepItem(-1);
      if (edge(5)) stepItem(+1);
      lastButtons = pressed;
    }
    requestAnimationFrame(pollGamepad);
  }

  // ------------------------------------------------------------------ other tabs, the server
  async function poll() {
    try {
      const res = await api(`/api/changes?since=${journalId}`, { timeout: 5000 });
      if (res.store_id !== S.store_id) {
        otherStore = true;
      } else {
        if (instance !== null && res.instance !== instance && serverUp) {
          note("The server was restarted; this page goes on where it was.");
        }
        instance = res.instance;
        markUp();
        let touched = false;
        for (const c of res.changes) {
          if (unsaved.has(c.row)) continue;                          // ours is newer
          if (c.id < (ackedAt.get(c.row) || 0)) continue;            // older than ours
          if (c.decision === "undo") decisions.delete(c.row);
          else decisions.set(c.row, { decision: c.decision, action: c.action });
          touched = true;
        }
        journalId = Math.max(journalId, res.journal_id);
        reviewed = res.reviewed;
        reviewedSegments = res.reviewed_segments;
        if (touched && !dragging) drawControls();
        if (restoreKept()) pump();
      }
    } catch (e) {
      if (e.network) markDown(e.message);
    }
    keep();
    drawList();
    drawProgress();
    drawUnsaved();
    drawBanner();
    setTimeout(poll, serverUp ? POLL_MS : POLL_DOWN_MS);   // notice a restarted server soon
  }

  // ------------------------------------------------------------------ start
  function bindControls() {
    for (const b of document.querySelectorAll("button")) {
      b.addEventListener("mousedown", (ev) => ev.preventDefault());   // keys stay with the page
    }
    $("btn-prev").addEventListener("click", () => stepItem(-1));
    $("btn-next").addEventListener("click", () => nextUnreviewed());
    $("btn-keep").addEventListener("click", (ev) => decide("keep", ev.timeStamp, { whole: false }));
    $("btn-remove").addEventListener("click", (ev) => decide("remove", ev.timeStamp, { whole: false }));
    $("btn-policy").addEventListener("click", (ev) => usePolicy(ev.timeStamp, { whole: false }));
    $("btn-undo").addEventListener("click", (ev) => undo(ev.timeStamp));
    $("btn-seg-keep").addEventListener("click", (ev) => decide("keep", ev.timeStamp));
    $("btn-seg-remove").addEventListener("click", (ev) => decide("remove", ev.timeStamp));
    $("btn-seg-policy").addEventListener("click", (ev) => usePolicy(ev.timeStamp));
    $("btn-retry").addEventListener("click", () => retryNow());
    $("jump").addEventListener("submit", (ev) => {
      ev.preventDefault();
      const v = $("jump-episode").value.trim();
      if (/^\d+$/.test(v)) { $("jump-episode").blur(); jumpToEpisode(Number(v)); }
      else setStatus("type an episode number", "error");
    });
    $("list-scroll").addEventListener("scroll", drawList, { passive: true });
    $("list-inner").addEventListener("click", (ev) => {
      const item = ev.target.closest(".item");
      if (item) goto(firstUndecided(Number(item.dataset.item)));
    });
    window.addEventListener("resize", drawList);
    window.addEventListener("pagehide", () => keep(true));
    window.addEventListener("beforeunload", (ev) => {
      keep(true);
      if ([...unsaved.values()].some((u) => !u.refused)) { ev.preventDefault(); ev.returnValue = ""; }
    });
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
    for (const key of Object.keys(Q)) {
      for (const v of page[key]) Q[key].push(v);
    }
    for (let i = page.offset; i < page.offset + page.kind.length; i++) {
      for (let r = Q.start_row[i]; r < Q.stop_row[i]; r++) itemOfRow.set(r, i);
    }
  }

  async function start() {
    bindControls();
    bindPointer();
    bindKeys();
    bindGamepad();
    watch($("frame-img"));
    watch($("path-img"));
    if (!TOKEN) setStatus("no token in the URL: open the link `demosift review` printed", "error");
    S = await api("/api/session");
    instance = S.instance;
    $("title").textContent = `· ${S.title}`;
    $("label-x").textContent = S.action_names[0] || "";
    $("label-y").textContent = S.action_dim > 1 ? S.action_names[1] : "";
    $("list-title").replaceChildren(
      document.createTextNode(hasSegments() ? "review queue " : "flagged frames "),
      Object.assign(document.createElement("small"), {
        textContent: hasSegments() ? "highest score first" : "highest error first",
      }),
    );
    journalId = S.journal_id;
    reviewed = S.reviewed;
    reviewedSegments = S.reviewed_segments;
    buildFixInputs();
    drawProgress();
    const [first, snapshot] = await Promise.all([
      api(`/api/queue?offset=0&limit=${PAGE}`),
      api("/api/corrections"),
    ]);
    addPage(first);
    snapshot.row.forEach((row, i) => decisions.set(row, { decision: snapshot.decision[i], action: snapshot.action[i] }));
    journalId = Math.max(journalId, snapshot.journal_id);
    const kept = restoreKept(true);   // decisions this browser kept unsaved, shown over the server's
    const hash = /#row=(\d+)/.exec(location.hash);
    const shown = (hash ? goto(Number(hash[1])) : Promise.resolve(false))   // reload: same frame
      .then((ok) => (ok || S.resume_row === null ? ok : goto(S.resume_row)))   // else resume
      .then(() => { stats.firstFrameMs = performance.now(); });
    drawAll();
    for (let offset = PAGE; offset < first.total; offset += PAGE) {
      addPage(await api(`/api/queue?offset=${offset}&limit=${PAGE}`));
      drawList();
    }
    await shown;
    if (current) scrollListTo(current.row);
    if (!nItems()) setStatus("no flagged frames to review");
    if (kept) { note(`${kept} decision${kept > 1 ? "s" : ""} kept in this browser from before; sending.`); pump(); }
    stats.ready = true;
    stats.readyMs = performance.now();
    setTimeout(poll, POLL_MS);
  }

  start().catch((e) => {
    setStatus(`cannot start: ${e.message}`, "error");
    stats.errors.push(e.message);
  });
})();
