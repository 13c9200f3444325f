// The supervisor's page.  Served under a strict Content-Security-Policy: no inline script, and
// every text from the server (mission, world and labeller names) is set with textContent, never
// parsed as HTML.  The token is read from the address (?token= or #token=), removed from it at
// once, and kept in sessionStorage (this tab only); every request sends it as a header, so
// images and the event stream are fetched, not linked.
"use strict";
const $ = (id) => document.getElementById(id);
const TOKEN_KEY = "reefscout-token";

(function takeTokenFromAddress() {
  const q = new URLSearchParams(location.search), h = new URLSearchParams(location.hash.slice(1));
  const t = q.get("token") || h.get("token");
  if (t) sessionStorage.setItem(TOKEN_KEY, t);
  if (q.has("token") || h.has("token")) {
    q.delete("token");
    const rest = q.toString();
    history.replaceState(null, "", location.pathname + (rest ? `?${rest}` : ""));
  }
  localStorage.removeItem(TOKEN_KEY);  // earlier versions kept it there for ever
})();
$("token").value = sessionStorage.getItem(TOKEN_KEY) || "";
$("token").addEventListener("change", () => {
  sessionStorage.setItem(TOKEN_KEY, $("token").value);
  newMissionForm().catch(() => {}); loadMissions();
});

// el("td", {className: "x"}, "text", child): an element whose strings are text nodes
function el(tag, props, ...children) {
  const e = document.createElement(tag);
  Object.assign(e, props || {});
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function api(url, opts = {}) {
  const headers = Object.assign({ Authorization: `Bearer ${$("token").value}` }, opts.headers || {});
  return fetch(url, Object.assign({}, opts, { headers, referrerPolicy: "no-referrer" }));
}
async function getJSON(url) { const r = await api(url); if (!r.ok) throw new Error(`${r.status}: ${await r.text()}`); return r.json(); }

let mid = null, state = null, queries = [], stream = null, layerImg = new Image(), lastLayer = 0, lastPlans = -1;

function missionLabel(m) {
  return `${m.id}: ${m.name} (${m.world}${m.robots > 1 ? `, ${m.robots} robots` : ""}, ${m.resuming ? "resuming" : m.status})`;
}

async function listMissions() {  // the selector's options, with each mission's status now
  const ms = await getJSON("/api/missions");
  const sel = $("mission-select");
  const key = JSON.stringify(ms.map(missionLabel));
  if (key !== sel.dataset.key) {  // an open list stays open
    sel.replaceChildren(...ms.map(m => el("option", { value: String(m.id) }, missionLabel(m))));
    sel.dataset.key = key;
  }
  if (mid !== null) sel.value = String(mid);
  return ms;
}

async function loadMissions() {
  try {
    const ms = await listMissions();
    if (ms.length && mid === null) { mid = ms[ms.length - 1].id; $("mission-select").value = String(mid); }
    if (mid !== null) connect();
  } catch (e) { $("status").textContent = String(e); }
}
$("mission-select").addEventListener("change", (e) => { mid = +e.target.value; connect(); });
$("layer").addEventListener("change", () => refreshLayer());
$("batch-toggle").addEventListener("change", renderPending);

// server-sent events read through fetch (EventSource cannot send the token header)
function connect() {
  if (stream) stream.abort();
  const ctl = stream = new AbortController();
  refresh();
  (async () => {
    while (!ctl.signal.aborted) {
      try {
        const r = await api(`/api/missions/${mid}/events`, { signal: ctl.signal });
        if (!r.ok) throw new Error(`events: ${r.status}`);
        const reader = r.body.getReader(), dec = new TextDecoder();
        let buf = "";
        for (;;) {
          const { value, done } = await reader.read();
          if (done) break;
          buf += dec.decode(value, { stream: true });
          let i;
          while ((i = buf.indexOf("\n\n")) >= 0) { buf = buf.slice(i + 2); refresh(); }
        }
      } catch (e) { if (ctl.signal.aborted) return; }
      await new Promise(res => setTimeout(res, 2000));  // reconnect
    }
  })();
}

let busy = false;
async function refresh() {
  if (busy || mid === null) return; busy = true;
  try {
    const st = await getJSON(`/api/missions/${mid}/state`);
    if (st.starting) {  // the server is still building the world and its robots
      $("status").textContent = `mission ${st.id} (${st.name}) is starting…`;
      busy = false; setTimeout(refresh, 1000); return;
    }
    state = st;
    queries = await getJSON(`/api/missions/${mid}/queries`);
    $("sim-time").textContent = `${state.t.toFixed(0)} / ${state.duration_s.toFixed(0)} s` + (state.done ? " (done)" : state.paused ? " (paused)" : "");
    const res = $("resuming");
    res.classList.toggle("hidden", !state.resuming);
    res.textContent = state.resuming ? `resuming after a restart: ${(100 * state.resume_progress).toFixed(0)} % replayed` : "";
    $("found").textContent = String(state.found);
    $("plan-count").textContent = String(state.n_plans);
    const fleet = state.robots.length > 1;
    $("robots").textContent = fleet ? `${state.robots.length} robots, sharing ${state.fleet.sharing === "all" ? "labels and map" : "labels"}` : "";
    $("legend").textContent = fleet ? "each robot's colour: its path (thin), current plan (thick) and position (numbered disc); circles: queries (gold interesting, blue not, white pending)."
      : "white: path so far, red: current plan, yellow: robot, circles: queries (gold interesting, blue not, white pending).";
    renderLink();
    renderPending(); renderHistory(); drawModel();
    if (state.n_plans !== lastPlans || Date.now() - lastLayer > 3000) refreshLayer(); else drawMap();
  } catch (e) { $("status").textContent = String(e); }
  busy = false;
}

function renderLink() {
  const l = state.link, parts = [`link ${(l.bandwidth_bps / 1000).toFixed(2)} kbit/s, ${l.transfer_s.toFixed(0)} s per image: `];
  if (state.done) parts.push("mission over");
  else if (l.in_flight) {
    const fill = el("div"); fill.style.width = `${(100 * l.in_flight.progress).toFixed(0)}%`;
    parts.push(`sending #${l.in_flight.id} `, el("span", { className: "bar inline-bar" }, fill));
  } else parts.push("idle");
  parts.push(`, ${queries.filter(q => q.status === "delivered").length} waiting for you`);
  $("link-status").replaceChildren(...parts.map(p => p instanceof Node ? p : document.createTextNode(p)));
}

async function blobURL(url) {
  const r = await api(url);
  if (!r.ok) throw new Error(String(r.status));
  return URL.createObjectURL(await r.blob());
}

async function refreshLayer() {
  lastLayer = Date.now(); lastPlans = state ? state.n_plans : -1;
  try {
    const url = await blobURL(`/api/missions/${mid}/layer/${$("layer").value}.png`);
    const img = new Image();
    img.onload = () => { const old = layerImg; layerImg = img; drawMap(); if (old.src.startsWith("blob:")) URL.revokeObjectURL(old.src); };
    img.src = url;
  } catch (e) { drawMap(); }  // busy (503) while resuming: keep the last one
}

function drawMap() {
  if (!state) return;
  const cv = $("map"), ctx = cv.getContext("2d");
  const [R, C] = state.grid, s = Math.min(cv.width / C, cv.height / R);
  ctx.fillStyle = "#000"; ctx.fillRect(0, 0, cv.width, cv.height);
  ctx.imageSmoothingEnabled = false;
  if (layerImg.complete && layerImg.width) ctx.drawImage(layerImg, 0, 0, C * s, R * s);
  const X = (c) => (c + .5) * s, Y = (r) => (R - r - .5) * s;
  const line = (pts, color, w) => { if (pts.length < 2) return; ctx.strokeStyle = color; ctx.lineWidth = w; ctx.beginPath();
    ctx.moveTo(X(pts[0][1]), Y(pts[0][0])); for (const p of pts) ctx.lineTo(X(p[1]), Y(p[0])); ctx.stroke(); };
  const fleet = state.robots.length > 1;
  if (!fleet) {
    line(state.path, "rgba(255,255,255,.8)", 1);
    line([state.pos, ...state.plan], "rgba(255,60,60,.9)", 1.5);
  } else {
    state.robots.forEach((r, i) => {  // a dark edge under each line keeps it visible on any layer
      line(r.path, "rgba(0,0,0,.6)", 3); line(r.path, ROBOT_COLOURS[i % 8], 1.2);
      line([r.pos, ...r.plan], "rgba(0,0,0,.7)", 4.5); line([r.pos, ...r.plan], ROBOT_COLOURS[i % 8], 2.5);
    });
  }
  for (const q of queries) {
    ctx.beginPath(); ctx.arc(X(q.cell_c), Y(q.cell_r), Math.max(3, Math.min(s * .45, 9)), 0, 7);
    ctx.fillStyle = q.status === "answered" ? (q.label ? "#ffd166" : "#6c9bd2") : q.status === "unsure" ? "#aaa" : "#fff";
    ctx.fill(); ctx.strokeStyle = "#000"; ctx.stroke();
  }
  if (!fleet) { ctx.beginPath(); ctx.arc(X(state.pos[1]), Y(state.pos[0]), Math.max(4, Math.min(s * .6, 10)), 0, 7); ctx.fillStyle = "#ffee00"; ctx.fill(); return; }
  const rad = Math.max(6, Math.min(s * .8, 11));
  state.robots.forEach((r, i) => {
    ctx.beginPath(); ctx.arc(X(r.pos[1]), Y(r.pos[0]), rad, 0, 7); ctx.fillStyle = ROBOT_COLOURS[i % 8]; ctx.fill(); ctx.strokeStyle = "#000"; ctx.stroke();
    ctx.fillStyle = "#000"; ctx.font = `bold ${Math.round(rad * 1.3)}px sans-serif`; ctx.textAlign = "center"; ctx.textBaseline = "middle";
    ctx.fillText(String(i), X(r.pos[1]), Y(r.pos[0])); ctx.textAlign = "start"; ctx.textBaseline = "alphabetic";
  });
}
const ROBOT_COLOURS = ["#ffee00", "#ff5fd2", "#4dffdf", "#ff9f43", "#a0ff4d", "#ff4d4d", "#c29bff", "#ffffff"];

// learned missions' classes are the robots' own topics, numbered as they found them
function kindName() { return state && state.semantics !== "truth" ? "topic" : "class"; }

function drawModel() {
  $("kind").textContent = kindName();
  const cv = $("model"), ctx = cv.getContext("2d"), m = state.model, k = m.mean.length;
  ctx.clearRect(0, 0, cv.width, cv.height);
  const w = cv.width / k, H = cv.height - 20;
  for (let i = 0; i < k; i++) {
    ctx.fillStyle = "#06d6a0"; ctx.fillRect(i * w + 4, H * (1 - m.mean[i]), w - 8, H * m.mean[i]);
    ctx.strokeStyle = "#fff"; ctx.beginPath(); ctx.moveTo(i * w + w / 2, H * (1 - m.lo[i])); ctx.lineTo(i * w + w / 2, H * (1 - m.hi[i])); ctx.stroke();
    ctx.fillStyle = "#9ab"; ctx.fillText(`${kindName()} ${i}`, i * w + 4, cv.height - 5);
  }
}

function queryImage(q, kind, alt, caption) {
  const img = el("img", { alt });
  const load = (tries) => blobURL(`/api/missions/${mid}/queries/${q.idx}/image?kind=${kind}`)
    .then(u => { img.src = u; })
    .catch(() => { if (tries < 5) setTimeout(() => load(tries + 1), 1000); });
  load(0);
  return el("figure", {}, img, el("figcaption", {}, caption));
}

function card(q) {
  const z = q.z.map((v, i) => [v, i]).filter(([v]) => v > .05).sort((a, b) => b[0] - a[0]).map(([v, i]) => `${kindName()} ${i}: ${(100 * v).toFixed(0)}%`).join(", ");
  const head = el("div", { className: "muted" }, `query #${q.idx}`);
  if (state && state.robots.length > 1) head.append(" from robot ", el("b", { className: "robot" }, q.robot));
  head.append(`, sent at ${q.sent_s.toFixed(0)} s from cell (${q.cell_r}, ${q.cell_c}); value ${q.value === null ? "-" : q.value.toFixed(2)} targets; habitat ${z}`);
  const button = (cls, label, text) => {
    const b = el("button", { className: cls, type: "button" }, text);
    b.addEventListener("click", () => answer(q.idx, label));
    return b;
  };
  const c = el("div", { className: "card" }, head,
    el("div", { className: "imgs" }, queryImage(q, "raw", "as received", "as received (50 kB)"),
       queryImage(q, "corrected", "colour-corrected", "DeepSeeColor")),
    button("answer-interesting", "interesting", "Interesting"), button("answer-not", "not", "Not interesting"),
    button("answer-unsure", "unsure", "Unsure"));
  c.dataset.idx = String(q.idx);
  return c;
}

let shown = null;  // the pending cards on show, as their ids joined; null: unknown
function renderPending() {
  const pend = queries.filter(q => q.status === "delivered");
  const list = $("batch-toggle").checked ? pend : pend.slice(0, 1);
  const key = list.map(q => q.idx).join(",");
  if (key === shown) return; shown = key;
  $("pending").replaceChildren(...(list.length ? list.map(card) : [el("p", { className: "muted" }, "No query waiting.")]));
}

function renderHistory() {
  const done = queries.filter(q => q.status === "answered" || q.status === "unsure").reverse();
  $("history").replaceChildren(...done.map(q => el("tr", {},
    ...[q.idx, q.robot, q.sent_s.toFixed(0), `${q.cell_r},${q.cell_c}`, q.value === null ? "-" : q.value.toFixed(2),
        q.status === "unsure" ? "unsure" : q.label ? "interesting" : "not", q.labeller || ""].map(v => el("td", {}, v)))));
}

async function answer(idx, label) {
  const r = await api(`/api/missions/${mid}/queries/${idx}/answer`, { method: "POST",
    headers: { "Content-Type": "application/json" }, body: JSON.stringify({ label, who: "browser" }) });
  $("status").textContent = r.ok ? `answered #${idx}: ${label}` : `answer failed (${r.status}): ${await r.text()}`;
  shown = null; refresh();  // null: re-render even if a refresh begun before the answer drew the card again
}

document.addEventListener("keydown", (e) => {
  if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
  const first = queries.find(q => q.status === "delivered");
  if (!first) return;
  const k = e.key.toLowerCase();
  if (k === "y" || k === "1") answer(first.idx, "interesting");
  else if (k === "n" || k === "0") answer(first.idx, "not");
  else if (k === "u" || k === "?") answer(first.idx, "unsure");
});

async function newMissionForm() {  // the choices the server offers
  const worlds = await getJSON("/api/worlds"), info = await getJSON("/api/info");
  $("nm-world").replaceChildren(...worlds.map(w => el("option", { value: w }, w)));
  $("nm-bandwidth").replaceChildren(...info.bandwidths_bps.filter(b => b <= 13200).map(b =>
    el("option", { value: String(b / 1000), selected: b === 3300 }, `${(b / 1000).toFixed(3).replace(/0+$/, "").replace(/\.$/, "")} kbit/s`)));
}
$("nm-start").addEventListener("click", async () => {
  const robots = +$("nm-robots").value;
  const spec = { world: $("nm-world").value, bandwidth_kbps: +$("nm-bandwidth").value, robots,
                 semantics: $("nm-semantics").value, name: robots > 1 ? `fleet of ${robots}` : "mission" };
  const r = await api("/api/missions", { method: "POST", body: JSON.stringify(spec),
    headers: { "Content-Type": "application/json" } });
  if (!r.ok) { $("status").textContent = `new mission failed (${r.status}): ${await r.text()}`; return; }
  mid = (await r.json()).id;
  $("status").textContent = `started mission ${mid}`;
  $("new-mission").open = false;
  await listMissions(); connect();
});

newMissionForm().catch((e) => { $("status").textContent = String(e); });
loadMissions();
setInterval(() => { if (mid === null) loadMissions(); else listMissions().catch(() => {}); }, 5000);
