// The operator dashboard: polls /status.json (every second), /trends.json and /fleet.json (every
// 5 s) and redraws. No framework: a few tables and inline SVG sparklines. Every robot row carries
// data-robot and data-state, which the browser test reads.
"use strict";

const MAX_ROWS = 500; // a bigger fleet shows its first 500 robots (by cell, then id)
const REJECTED = {
  malformed: "not JSON (or not UTF-8)",
  oversized: "a record or batch over the size limit",
  schema: "wrong schema version, or fields missing or of the wrong type",
  range: "a value outside its accepted range (see docs/fleet.md, Payloads)",
  identity: "robot or cell differs from the key, or a robot id claimed from a second cell",
  overload: "the coordinator's input queue was full: it is falling behind",
  key: "published on a key that is not a plain fleet key (wildcards, another site, bad names)",
  seq_jump: "a robot's sequence number jumped implausibly far (spoofing or a reset robot)",
  stale: "a duplicate or late record (seq not above the robot's last one): not applied",
  sim_time_jump: "a record's sim time implausibly far ahead of the robot's last one",
  admission_unknown: "a robot id that is not in the declared fleet",
  admission_cap: "a new robot id beyond the admission cap",
  admission_rate: "new robot ids arriving faster than the enrolment rate (per second or message)",
};
const BLOCKED = {
  k_per_cell: "cell slot limit",
  workspace_mutex: "workspace mutex",
  reserved: "reserved for an older request",
  offline: "offline",
  operator_order: "operator order",
  none: "next tick",
};
let trends = { robots: {} };
const live = {}; // robot -> [t, error_mm] seen by this page since the last server sample
let lastOk = 0;

function series(id, t, errMm, online) {
  // server samples (every period_s) then what this page polled since the last of them
  const server = trends.robots[id] || [];
  const since = server.length ? server[server.length - 1][0] : -Infinity;
  const mine = (live[id] = (live[id] || []).filter((p) => p[0] > since));
  if (!mine.length || mine[mine.length - 1][0] < t) mine.push([t, online ? errMm : null]);
  return server.concat(mine);
}

const $ = (sel) => document.querySelector(sel);
function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k.startsWith("data-")) e.setAttribute(k, v);
    else e[k] = v;
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}
const clock = (t) => new Date(t * 1000).toLocaleTimeString([], { hour12: false });
function ago(s) {
  if (s < 1) return "now";
  if (s < 90) return `${s.toFixed(0)} s ago`;
  if (s < 5400) return `${(s / 60).toFixed(0)} min ago`;
  return `${(s / 3600).toFixed(1)} h ago`;
}
function fill(tbody, rows, cols) {
  tbody.replaceChildren(...rows);
  if (!rows.length) {
    tbody.append(el("tr", {}, el("td", { class: "empty", colSpan: cols }, "none")));
  }
}

function sparkline(points, limit) {
  const w = 120, h = 24;
  const svg = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  svg.setAttribute("class", "spark");
  svg.setAttribute("width", w);
  svg.setAttribute("height", h);
  const vals = (points || []).map((p) => p[1]).filter((v) => v !== null);
  if (vals.length < 2) return svg;
  const top = Math.max(limit * 1.2, ...vals);
  const n = points.length;
  const xy = (i, v) => `${((i / (n - 1)) * w).toFixed(1)},${(h - (v / top) * h).toFixed(1)}`;
  const lim = document.createElementNS(svg.namespaceURI, "line");
  const ly = (h - (limit / top) * h).toFixed(1);
  Object.entries({ x1: 0, x2: w, y1: ly, y2: ly, stroke: "#c62828", "stroke-dasharray": "3 2" })
    .forEach(([k, v]) => lim.setAttribute(k, v));
  svg.append(lim);
  const line = document.createElementNS(svg.namespaceURI, "polyline");
  const pts = points.map((p, i) => (p[1] === null ? null : xy(i, p[1]))).filter(Boolean);
  line.setAttribute("points", pts.join(" "));
  line.setAttribute("fill", "none");
  line.setAttribute("stroke", "#1d5fa8");
  line.setAttribute("stroke-width", "1.5");
  svg.append(line);
  return svg;
}

function card(label, value, title = "") {
  return el("div", { class: "card", title }, el("b", {}, value), label);
}

function render(st) {
  const now = st.t;
  const limitMm = (st.limits && st.limits.error_mm) || 0.5;
  const staleS = (st.limits && st.limits.stale_after_s) || 3;
  ownPrefix = st.prefix || st.site;
  $("#site").textContent = st.group ? `site ${st.site}, cell group ${st.group}` : `site ${st.site}`;
  $("#limit").textContent = `(${limitMm} mm)`;
  $("#updated").textContent = `snapshot ${clock(now)}`;
  document.title = `fleetcal ${st.site}`;
  const robots = Object.entries(st.robots || {}); // one page of the fleet (robots_total)
  const total = st.robots_total ?? robots.length;
  const g = st.gauges || {};
  const count = (s) => robots.filter(([, v]) => v.state === s).length;
  const over = robots.filter(([, v]) => v.online && v.error_mm > limitMm).length;
  const rejected = Object.entries(st.counters || {}).filter(([k]) => k.startsWith("rejected_"));
  const nRejected = rejected.reduce((a, [, v]) => a + v, 0);
  $("#summary").replaceChildren(
    card("robots", total),
    card("online", g.robots_online ?? robots.length - count("offline")),
    card("calibrating", g.robots_calibrating ?? count("calibrating")),
    card("offline", total - (g.robots_online ?? robots.length - count("offline"))),
    card("over the limit", over, `reported error above ${limitMm} mm`),
    card("commands in flight", (st.inflight || []).length),
    card("waiting", (st.waiting || st.requests || []).length),
    card("inputs rejected", nRejected),
  );

  const waitingFor = {};
  for (const w of st.waiting || []) waitingFor[w.robot] = w;
  robots.sort(([a, x], [b, y]) => (x.cell + "/" + a).localeCompare(y.cell + "/" + b));
  const shown = robots.slice(0, MAX_ROWS);
  $("#robot-note").textContent =
    total > shown.length ? `showing ${shown.length} of ${total} robots (the first by id)` : "";
  fill(
    $("#robots tbody"),
    shown.map(([id, v]) => {
      const known = v.error_mm != null; // null: not heard since the coordinator restarted
      const frac = known ? Math.min(v.error_mm / limitMm, 1.5) : 0;
      const isOver = known && v.error_mm > limitMm;
      const bar = el("span", { class: "bar" + (isOver ? " over" : "") }, el("i"));
      bar.firstChild.style.width = `${Math.min(frac / 1.5, 1) * 100}%`;
      const w = waitingFor[id];
      return el(
        "tr",
        { class: isOver ? "over" : "", "data-robot": id, "data-state": v.state },
        el("td", {}, v.cell),
        el("td", {}, id),
        el("td", {}, el("span", { class: `chip ${v.state}` }, v.state)),
        el("td", { class: "err" }, bar, known ? `${v.error_mm.toFixed(3)} / ${limitMm} mm` : "unknown"),
        el("td", {}, sparkline(series(id, now, v.error_mm, v.online && known), limitMm)),
        v.last_seen_s == null
          ? el("td", { title: "no record since the coordinator restarted" }, "not since restart")
          : el("td", { title: clock(now - v.last_seen_s) }, ago(v.last_seen_s)),
        el("td", {}, v.calibrations),
        el("td", {}, w ? `${w.trigger}: ${BLOCKED[w.blocked_by] || w.blocked_by}` : ""),
      );
    }),
    8,
  );

  fill(
    $("#inflight tbody"),
    (st.inflight || []).map((c) =>
      el(
        "tr",
        { "data-cmd": c.cmd_id },
        el("td", {}, c.cmd_id),
        el("td", {}, c.robot_id),
        el("td", {}, c.cell),
        el("td", {}, c.action),
        el("td", {}, c.reason),
        el("td", {}, c.attempt),
        el("td", {}, c.accepted ? "accepted, calibrating" : "not yet"),
        el("td", { title: clock(c.issued_at) }, `${clock(c.issued_at)} (${ago(now - c.issued_at)})`),
      ),
    ),
    8,
  );

  fill(
    $("#queue tbody"),
    (st.waiting || []).map((w, i) =>
      el(
        "tr",
        { "data-robot": w.robot, "data-blocked": w.blocked_by },
        el("td", {}, i + 1),
        el("td", {}, w.robot),
        el("td", {}, w.cell),
        el("td", {}, w.trigger),
        el("td", {}, w.severity.toFixed(2)),
        el("td", {}, `${clock(w.since)} (${ago(w.waiting_s)})`),
        el("td", { class: "why" }, `${BLOCKED[w.blocked_by] || w.blocked_by}: ${w.why}`),
      ),
    ),
    7,
  );

  const offline = robots.filter(([, v]) => v.state === "offline");
  $("#offline").replaceChildren(
    ...(offline.length
      ? offline.map(([id, v]) => {
          if (v.last_seen_s == null) {
            // restored from the journal: no record since the coordinator restarted
            return el(
              "li",
              { "data-robot": id },
              el("b", {}, `${v.cell}/${id}`),
              ": no record since the coordinator restarted; it comes back with its next record.",
            );
          }
          const why =
            v.last_seen_s > staleS
              ? `no telemetry for ${v.last_seen_s.toFixed(0)} s (stale after ${staleS} s), or ` +
                "its liveliness token went away: process stopped, crashed or lost the network"
              : "its liveliness token went away: the robot process ended or lost the network";
          return el(
            "li",
            { "data-robot": id },
            el("b", {}, `${v.cell}/${id}`),
            `: last seen ${clock(now - v.last_seen_s)} (${ago(v.last_seen_s)}); ${why}. ` +
              "Its slot is freed; it comes back with its next record.",
          );
        })
      : [el("li", { class: "empty" }, "none")]),
  );

  fill(
    $("#rejected tbody"),
    rejected
      .filter(([, n]) => n > 0)
      .map(([k, n]) => {
        const reason = k.slice("rejected_".length);
        const base = reason.replace(/^ack_/, "");
        const what = (REJECTED[base] || "see docs/fleet.md") + (reason.startsWith("ack_") ? " (in an ack)" : "");
        return el("tr", { "data-reason": reason }, el("td", {}, reason), el("td", {}, n), el("td", { class: "why" }, what));
      }),
    3,
  );
}

async function poll() {
  try {
    const r = await fetch("status.json", { cache: "no-store" });
    if (!r.ok) throw new Error(r.status);
    render(await r.json());
    lastOk = Date.now();
  } catch (e) {
    /* keep the last picture; the header says it is stale */
  }
  const age = lastOk ? (Date.now() - lastOk) / 1000 : Infinity;
  const conn = $("#conn");
  conn.textContent = age > 5 ? ` (no answer from the coordinator for ${isFinite(age) ? age.toFixed(0) + " s" : "ever"})` : "";
  conn.className = age > 5 ? "conn stale" : "conn";
}

async function pollTrends() {
  try {
    const r = await fetch("trends.json", { cache: "no-store" });
    if (r.ok) trends = await r.json();
  } catch (e) {
    /* sparklines wait for the next try */
  }
}

let ownPrefix = null; // this coordinator's shard, from /status.json

function renderShards(fleet) {
  const shards = fleet.shards || [];
  $("#shards-section").hidden = shards.length === 0;
  const now = fleet.t || Date.now() / 1000;
  fill(
    $("#shards tbody"),
    shards.map((s) => {
      const d = s.last_decision;
      const last = d ? `${d.kind} ${d.robot} (${d.reason}), ${ago(now - d.t)}` : "none yet";
      return el(
        "tr",
        { "data-shard": s.prefix, class: s.prefix === ownPrefix ? "own" : "" },
        el("td", {}, s.prefix),
        el("td", {}, s.robots),
        el("td", {}, s.online),
        el("td", {}, s.stale),
        el("td", {}, s.calibrating),
        el("td", {}, s.queue),
        el("td", {}, last),
      );
    }),
    7,
  );
}

async function pollFleet() {
  try {
    const r = await fetch("fleet.json", { cache: "no-store" });
    if (r.ok) renderShards(await r.json());
  } catch (e) {
    /* the shard table waits for the next try */
  }
}

pollTrends().then(poll);
pollFleet();
setInterval(poll, 1000);
setInterval(pollTrends, 5000);
setInterval(pollFleet, 5000);
