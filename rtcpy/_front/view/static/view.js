// The live page of `rtcpy run --view`: polls /api/live (every 100 ms) and /api/system (every 1 s), each poll
// set once the previous answer came (never piling up on a slow system); every action goes through
// /api/request (application/json: the server refuses any other POST), and a refusal is shown as the CLI shows it.
"use strict";
const STATES = ["INITIAL", "NO_OBSTACLE", "STOP", "WAITING", "AVOID", "WARNING", "RUNNING"];
const COLORS = { INITIAL: "#888", NO_OBSTACLE: "#2a9d3a", RUNNING: "#2a9d3a", WARNING: "#e9a100",
                 STOP: "#d62828", WAITING: "#d62828", AVOID: "#7b2cbf" };
let live = null;
let trail = [], trailEnd = 0;  // the page's copy of the trail: /api/trail once, then /api/live's tails
const TRAIL = 2000;
let world = null;  // the static world (walls, boxes, posts) from /api/system, when an instance gives it
let bodyRadius = 0.3;
// what the last draw put on the canvas (read by the browser test): shapes drawn, and world → pixel
window.rtcpyView = { drawn: {}, toPx: null };
const WORLD = { wall: "#222", box: "#8d99ae", post: "#8d99ae", mover: "#f4a261" };

async function getJSON(path) { const r = await fetch(path, { cache: "no-store" }); return r.json(); }

async function ask(msg) {
  const r = await fetch("/api/request", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(msg) });
  const a = await r.json();
  document.getElementById("error").textContent = a.ok ? "" : `rtcpy ${msg.verb}: ${a.error}`;
  refreshSystem();
  return a;
}

function find(suffix) {
  if (!live) return null;
  for (const [k, v] of Object.entries(live.latest)) if (k.endsWith(suffix)) return v;
  return null;
}

function arc(ctx, pose, v, w, color, toPx) {
  // the arc a velocity (v m/s, w rad/s) drives in 2 s, from the robot's pose
  ctx.strokeStyle = color; ctx.lineWidth = 2; ctx.beginPath();
  let x = pose.x, y = pose.y, th = pose.h; const dt = 0.05;
  ctx.moveTo(...toPx(x, y));
  for (let t = 0; t < 2; t += dt) { x += v * Math.cos(th) * dt; y += v * Math.sin(th) * dt; th += w * dt; ctx.lineTo(...toPx(x, y)); }
  ctx.stroke();
}

function draw() {
  const c = document.getElementById("world");
  c.width = c.clientWidth; c.height = c.clientHeight;
  const ctx = c.getContext("2d");
  ctx.clearRect(0, 0, c.width, c.height);
  if (!live || !live.pose_port || !live.latest[live.pose_port]) return;
  const p = live.latest[live.pose_port].data;
  const pose = { x: p.position.x, y: p.position.y, h: p.heading };
  const pts = trail.length ? trail : [[pose.x, pose.y]];
  let minx = Math.min(...pts.map(q => q[0]), pose.x) - 3, maxx = Math.max(...pts.map(q => q[0]), pose.x) + 3;
  let miny = Math.min(...pts.map(q => q[1]), pose.y) - 3, maxy = Math.max(...pts.map(q => q[1]), pose.y) + 3;
  for (const [x, y] of worldPoints()) {  // the whole world in view, with a 0.5 m margin
    minx = Math.min(minx, x - 0.5); maxx = Math.max(maxx, x + 0.5); miny = Math.min(miny, y - 0.5); maxy = Math.max(maxy, y + 0.5);
  }
  const s = Math.min(c.width / (maxx - minx), c.height / (maxy - miny));
  const ox = (c.width - (maxx - minx) * s) / 2, oy = (c.height - (maxy - miny) * s) / 2;  // centred
  const toPx = (x, y) => [ox + (x - minx) * s, c.height - oy - (y - miny) * s];
  window.rtcpyView.toPx = toPx;
  ctx.strokeStyle = "#eee"; ctx.lineWidth = 1;  // 1 m grid
  for (let x = Math.ceil(minx); x < maxx; x++) { ctx.beginPath(); ctx.moveTo(...toPx(x, miny)); ctx.lineTo(...toPx(x, maxy)); ctx.stroke(); }
  for (let y = Math.ceil(miny); y < maxy; y++) { ctx.beginPath(); ctx.moveTo(...toPx(minx, y)); ctx.lineTo(...toPx(maxx, y)); ctx.stroke(); }
  window.rtcpyView.drawn = drawWorld(ctx, toPx, s);
  ctx.strokeStyle = "#4361ee"; ctx.lineWidth = 1.5; ctx.beginPath();  // trail
  pts.forEach((q, i) => i ? ctx.lineTo(...toPx(q[0], q[1])) : ctx.moveTo(...toPx(q[0], q[1]))); ctx.stroke();
  ctx.fillStyle = "#333";  // scan points, robot frame → world
  for (const [sx, sy] of live.scan || []) {
    const wx = pose.x + sx * Math.cos(pose.h) - sy * Math.sin(pose.h), wy = pose.y + sx * Math.sin(pose.h) + sy * Math.cos(pose.h);
    const [px, py] = toPx(wx, wy); ctx.fillRect(px - 1, py - 1, 2, 2);
  }
  const obs = find("Urg_to_Obstacles0.obstacle") || find(".obstacle");
  if (obs) {  // circles in the robot frame → world
    ctx.fillStyle = "rgba(214,40,40,0.6)";
    for (const o of obs.obstacles) {
      const wx = pose.x + o.x * Math.cos(pose.h) - o.y * Math.sin(pose.h), wy = pose.y + o.x * Math.sin(pose.h) + o.y * Math.cos(pose.h);
      ctx.beginPath(); ctx.arc(...toPx(wx, wy), Math.max(2, o.r * s), 0, 2 * Math.PI); ctx.fill();
    }
  }
  const cmd = find("PathFollower0.vel"), chosen = find("CollisionDetection0.out_vel");
  if (cmd) arc(ctx, pose, cmd.data.vx, cmd.data.va, "#999", toPx);
  if (chosen) arc(ctx, pose, chosen.data.vx, chosen.data.va, "#2a9d3a", toPx);
  ctx.fillStyle = "rgba(67,97,238,0.35)"; ctx.strokeStyle = "#4361ee";  // footprint and heading
  ctx.beginPath(); ctx.arc(...toPx(pose.x, pose.y), bodyRadius * s, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  ctx.beginPath(); ctx.moveTo(...toPx(pose.x, pose.y));
  ctx.lineTo(...toPx(pose.x + bodyRadius * Math.cos(pose.h), pose.y + bodyRadius * Math.sin(pose.h))); ctx.stroke();
  const st = find(".state");
  const name = st ? (STATES[st.id] || String(st.id)) : "?";
  const el = document.getElementById("state"); el.textContent = name; el.style.background = COLORS[name] || "#888";
  document.getElementById("vel").textContent = cmd ? ` commanded v=${cmd.data.vx.toFixed(2)} m/s w=${cmd.data.va.toFixed(2)} rad/s` : "";
  document.getElementById("clock").textContent = ` pose x=${pose.x.toFixed(2)} y=${pose.y.toFixed(2)}`;
}

function worldPoints() {
  // every corner and end point of the static world [m], for the framing
  if (!world) return [];
  const out = [];
  for (const [x1, y1, x2, y2] of world.walls) out.push([x1, y1], [x2, y2]);
  for (const corners of world.boxes) out.push(...corners);
  for (const [x, y, r] of world.circles) out.push([x - r, y - r], [x + r, y + r]);
  return out;
}

function drawWorld(ctx, toPx, s) {
  // walls (lines), boxes (filled polygons), posts (discs) and the movers where they are now (people)
  const n = { walls: 0, boxes: 0, circles: 0, movers: 0 };
  if (world) {
    ctx.strokeStyle = WORLD.wall; ctx.lineWidth = 3;
    for (const [x1, y1, x2, y2] of world.walls) {
      ctx.beginPath(); ctx.moveTo(...toPx(x1, y1)); ctx.lineTo(...toPx(x2, y2)); ctx.stroke(); n.walls++;
    }
    ctx.fillStyle = WORLD.box;
    for (const corners of world.boxes) {
      ctx.beginPath(); corners.forEach(([x, y], i) => i ? ctx.lineTo(...toPx(x, y)) : ctx.moveTo(...toPx(x, y)));
      ctx.closePath(); ctx.fill(); n.boxes++;
    }
    ctx.fillStyle = WORLD.post;
    for (const [x, y, r] of world.circles) { ctx.beginPath(); ctx.arc(...toPx(x, y), Math.max(2, r * s), 0, 2 * Math.PI); ctx.fill(); n.circles++; }
  }
  ctx.fillStyle = WORLD.mover;
  for (const [x, y, r] of live.movers || []) { ctx.beginPath(); ctx.arc(...toPx(x, y), Math.max(2, r * s), 0, 2 * Math.PI); ctx.fill(); n.movers++; }
  return n;
}

function el(tag, cls, text) { const e = document.createElement(tag); if (cls) e.className = cls; if (text !== undefined) e.textContent = text; return e; }

// -- the system diagram (as RTSystemEditor's): instances as boxes in rows by their distance from a source,
// in-ports on a box's top edge, out-ports on its bottom edge, one arrow per connector from its out-port to its
// in-port with its counters at the middle; an arrow back up (a feedback loop) goes around the boxes, in a lane
// of its own right of them. SVG, redrawn from /api/system.
const SVGNS = "http://www.w3.org/2000/svg";
const BOX = { w: 170, h: 46, port: 64, gapx: 40, gapy: 86, pad: 20 };
const STATE_COLOR = new Map([["ACTIVE", "#2a9d3a"], ["INACTIVE", "#4361ee"], ["ERROR", "#d62828"], ["CREATED", "#888"]]);
const STATE_COLOR_OF = state => STATE_COLOR.get(state) || "#888";

function svg(tag, attrs, text) {
  const e = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

function layers(instances) {
  // row of each instance: breadth-first from those no connector feeds (sources), then any left (cycles).
  // Maps, never plain objects: an instance may be called `constructor`, `toString` or `__proto__`.
  const next = new Map(), fed = new Set(), row = new Map();
  for (const inst of instances) next.set(inst.instance, []);
  for (const inst of instances) for (const p of inst.ports) if (p.direction === "out") for (const k of p.connectors) {
    const to = k.to.split(".")[0];
    if (next.has(to) && to !== inst.instance) { next.get(inst.instance).push(to); fed.add(to); }
  }
  let queue = instances.map(i => i.instance).filter(n => !fed.has(n));
  for (const n of queue) row.set(n, 0);
  for (;;) {
    while (queue.length) {
      const n = queue.shift();
      for (const m of next.get(n)) if (!row.has(m)) { row.set(m, row.get(n) + 1); queue.push(m); }
    }
    const left = instances.find(i => !row.has(i.instance));
    if (!left) break;
    row.set(left.instance, 0); queue = [left.instance];
  }
  return row;
}

function counters(stats) {
  // the counters shown on an arrow: written and read, and every loss that is not zero
  const loss = ["dropped", "overwritten", "superseded", "skipped", "timeouts", "send_failed", "closed_lost", "refused"]
    .filter(k => stats[k]).map(k => `${k} ${stats[k]}`);
  return [`w ${stats.written ?? 0} r ${stats.read ?? 0}`, ...loss].join(" · ");
}

function drawDiagram(sys) {
  const host = document.getElementById("diagram");
  const row = layers(sys.instances);
  const rows = [];
  for (const inst of sys.instances) (rows[row.get(inst.instance)] ||= []).push(inst);
  const at = new Map(), ports = new Map();  // instance → box; INST.PORT → [x, y] of its square's outer edge
  let width = 0;
  rows.forEach((insts, r) => {
    let x = BOX.pad;
    for (const inst of insts) {
      const ins = inst.ports.filter(p => p.direction === "in"), outs = inst.ports.filter(p => p.direction === "out");
      const w = Math.max(BOX.w, BOX.port * Math.max(ins.length, outs.length));
      const y = BOX.pad + r * (BOX.h + BOX.gapy);
      at.set(inst.instance, { x, y, w, ins, outs });
      ins.forEach((p, i) => { ports.set(`${inst.instance}.${p.name}`, [x + (i + 0.5) * w / ins.length, y]); });
      outs.forEach((p, i) => { ports.set(`${inst.instance}.${p.name}`, [x + (i + 0.5) * w / outs.length, y + BOX.h]); });
      x += w + BOX.gapx;
    }
    width = Math.max(width, x);
  });
  const height = BOX.pad * 2 + rows.length * (BOX.h + BOX.gapy) - BOX.gapy;
  const root = svg("svg", { viewBox: `0 0 ${width} ${height}`, width: "100%", id: "diagram-svg" });
  const defs = svg("defs", {});
  const marker = svg("marker", { id: "arrow", viewBox: "0 0 10 10", refX: 9, refY: 5, markerWidth: 7, markerHeight: 7, orient: "auto" });
  marker.append(svg("path", { d: "M0,0 L10,5 L0,10 z", fill: "#555" })); defs.append(marker); root.append(defs);
  for (const inst of sys.instances) {
    const b = at.get(inst.instance), g = svg("g", { class: "box", "data-instance": inst.instance });
    g.append(svg("rect", { x: b.x, y: b.y, width: b.w, height: BOX.h, rx: 5, fill: "#fff",
                           stroke: STATE_COLOR_OF(inst.state), "stroke-width": 2.5 }));
    g.append(svg("text", { x: b.x + b.w / 2, y: b.y + 19, "text-anchor": "middle", "font-size": 12, "font-weight": "bold" }, inst.instance));
    g.append(svg("text", { x: b.x + b.w / 2, y: b.y + 34, "text-anchor": "middle", "font-size": 10, fill: STATE_COLOR_OF(inst.state) }, inst.state));
    for (const [list, top] of [[b.ins, true], [b.outs, false]]) for (const p of list) {
      const [px, py] = ports.get(`${inst.instance}.${p.name}`);
      const sq = svg("rect", { x: px - 5, y: top ? py - 5 : py - 5, width: 10, height: 10, fill: top ? "#ddd" : "#555", class: "port" });
      sq.append(svg("title", {}, `${p.direction} ${inst.instance}.${p.name} ${p.type}`)); g.append(sq);
      g.append(svg("text", { x: px, y: top ? py - 8 : py + 15, "text-anchor": "middle", "font-size": 8, fill: "#555" }, p.name));
    }
    root.append(g);
  }
  let n = 0, lanes = 0;
  for (const inst of sys.instances) for (const p of inst.ports) if (p.direction === "out") for (const k of p.connectors) {
    const a = ports.get(k.from), b = ports.get(k.to);
    if (!a || !b) continue;  // a far end outside this system (CORBA)
    let d, lx, ly;
    if (b[1] > a[1]) {  // down to a lower row: a cubic from the out-port's edge to the in-port's
      const dy = Math.max(40, Math.abs(b[1] - a[1]) / 2);
      d = `M${a[0]},${a[1]} C${a[0]},${a[1] + dy} ${b[0]},${b[1] - dy} ${b[0]},${b[1]}`;
      // the middle of the cubic (its control points are symmetric): the mean of the two ends, shifted per arrow
      lx = (a[0] + b[0]) / 2 + 4; ly = (a[1] + b[1]) / 2 + (n % 3) * 10 - 10;
    } else {
      // back (or across one row): around every box, never through one. Down into the gap below the source's
      // row, right to a lane of its own beyond the widest row, up to the gap above the target's row, left to
      // its in-port: the horizontal runs lie in the gaps between rows, the vertical one right of every box.
      const lane = width + BOX.gapx / 2 + 12 * lanes++, below = a[1] + 18 + 4 * (lanes % 3), above = b[1] - 18 - 4 * (lanes % 3);
      d = `M${a[0]},${a[1]} L${a[0]},${below} L${lane},${below} L${lane},${above} L${b[0]},${above} L${b[0]},${b[1]}`;
      lx = lane + 4; ly = (below + above) / 2 + (n % 3) * 10 - 10;
    }
    const line = svg("path", { d, fill: "none", stroke: "#555", "stroke-width": 1.5, "marker-end": "url(#arrow)",
                               class: "connection", "data-id": k.id, "data-from": k.from, "data-to": k.to });
    line.append(svg("title", {}, `${k.id}: ${k.from} → ${k.to}\n` + Object.entries(k.stats).map(([s, v]) => `${s} ${v}`).join("\n")));
    root.append(line);
    const label = svg("text", { x: lx, y: ly, "font-size": 9, fill: "#333", class: "counters", "data-id": k.id }, counters(k.stats));
    root.append(label); n++;
  }
  // the back links' lanes and their labels widen the drawing (a label is ~ 5 px a character at 9 px)
  if (lanes) root.setAttribute("viewBox", `0 0 ${width + BOX.gapx / 2 + 12 * lanes + 160} ${height}`);
  host.replaceChildren(root);
}

async function refreshSystem() {
  const sys = await getJSON("/api/system");
  world = sys.world || null;
  const ctxs = document.getElementById("contexts"); ctxs.textContent = "";
  for (const [name, ec] of Object.entries(sys.contexts)) {
    const st = ec.stats || {};
    ctxs.append(el("div", "", `context ${name}: ${ec.rate} Hz, cycles ${st.cycles}, overruns ${st.overruns}`));
  }
  drawDiagram(sys);
  const box = document.getElementById("instances"); box.textContent = "";
  for (const inst of sys.instances) {
    const d = el("div", `inst ${inst.state}`); d.id = `inst-${inst.instance}`; d.dataset.state = inst.state;
    d.append(el("h3", "", `${inst.instance} (${inst.type}) ${inst.state}`));
    for (const verb of ["act", "deact", "reset"]) {
      const b = el("button", "", verb); b.dataset.verb = verb; b.onclick = () => ask({ verb, instance: inst.instance }); d.append(b);
    }
    if (inst.sets.length > 1) {
      const sel = el("select"); sel.id = `sets-${inst.instance}`;
      for (const s of inst.sets) { const o = el("option", "", s); o.value = s; o.selected = s === inst.active_set; sel.append(o); }
      sel.onchange = () => ask({ verb: "conf", instance: inst.instance, action: "act", set: sel.value });
      d.append(" set ", sel);
    } else d.append(` set ${inst.active_set}`);
    box.append(d);
  }
}

async function extendTrail() {
  // the tail holds the poses trailEnd - tail.length .. trailEnd - 1; a gap (the page fell behind) asks for all
  if (live.trail_end <= trailEnd) return;  // an answer older than the page's copy (a cached one) adds nothing
  const tail = live.trail, first = live.trail_end - tail.length;
  if (first > trailEnd) { const t = await getJSON("/api/trail"); trail = t.trail; trailEnd = t.trail_end; return; }
  trail.push(...tail.slice(trailEnd - first)); trailEnd = live.trail_end;
  if (trail.length > TRAIL) trail.splice(0, trail.length - TRAIL);
}

async function tick() { try { live = await getJSON("/api/live"); await extendTrail(); draw(); } catch (e) { /* the system stopped */ } }
// chained, not setInterval: the next request leaves once the last one has been answered
async function pollLive() { await tick(); setTimeout(pollLive, 100); }
async function pollSystem() { try { await refreshSystem(); } catch (e) { /* the system stopped */ } setTimeout(pollSystem, 1000); }
pollLive(); pollSystem();
