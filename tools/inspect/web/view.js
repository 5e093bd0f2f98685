// stereonav live view: frames by long-polling /frame.jpg, decisions by server-sent events.
"use strict";

const $ = (id) => document.getElementById(id);
const WINDOW_S = 30;             // seconds of history in the plot
const history = [];              // {t, angle_deg, backward, action, stale}
let frames = 0;
let directions = 0;
let lastFrameId = 0;
const frameTimes = [];

function setConnection(ok, text) {
  const el = $("connection");
  el.textContent = text;
  el.className = ok ? "ok" : "bad";
}

function sleep(ms) {
  return new Promise((resolve) => setTimeout(resolve, ms));
}

// ------------------------------------------------------------------ frames
async function pumpFrames() {
  const img = $("frame");
  for (;;) {
    try {
      const r = await fetch(`frame.jpg?after=${lastFrameId}&timeout=2`, { cache: "no-store" });
      if (r.status === 200) {
        const id = Number(r.headers.get("X-Frame-Id"));
        const blob = await r.blob();
        const old = img.src;
        img.src = URL.createObjectURL(blob);
        if (old.startsWith("blob:")) URL.revokeObjectURL(old);
        img.hidden = false;                // no broken image before the first frame
        $("waiting").hidden = true;
        lastFrameId = id;
        frames += 1;
        document.body.dataset.frames = String(frames);
        $("frames").textContent = String(frames);
        $("seq").textContent = r.headers.get("X-Seq") || "–";
        showScan(r.headers.get("X-Scan"));
        const now = performance.now();
        frameTimes.push(now);
        while (frameTimes.length > 1 && now - frameTimes[0] > 3000) frameTimes.shift();
        if (frameTimes.length > 1) {
          const fps = (frameTimes.length - 1) / ((now - frameTimes[0]) / 1000);
          $("fps").textContent = fps.toFixed(1);
        }
        setConnection(true, "live");
      } else if (r.status === 204) {
        setConnection(true, "connected, waiting for frames");
        if (frames === 0) {
          $("waiting").textContent = "connected; no frame yet: is a camera publishing " +
            "pairs for this robot (and disparity running)?";
        }
      } else {
        setConnection(false, `server said ${r.status}`);
        await sleep(1000);
      }
    } catch (err) {
      setConnection(false, "disconnected");
      await sleep(1000);
    }
  }
}

// -------------------------------------------------------------------- scan
// shown only once a scan is on the bus (the frame then carries X-Scan: its scan in brief)
function showScan(header) {
  if (!header) return;
  let s;
  try { s = JSON.parse(header); } catch (err) { return; }
  $("scan").hidden = false;
  document.body.dataset.scan = "1";
  $("scan-nearest").textContent = s.nearest_m === undefined ? "none within range"
    : `${s.nearest_m.toFixed(2)} m at ${(s.nearest_deg >= 0 ? "+" : "")}` +
      `${s.nearest_deg.toFixed(1)} deg (${s.nearest_deg >= 0 ? "left" : "right"})`;
  $("scan-shares").textContent = `${s.free_pct.toFixed(0)} % / ${s.unknown_pct.toFixed(0)} %` +
    ` of ${s.rays}`;
}

// --------------------------------------------------------------- decisions
function showDecision(d) {
  const action = $("action");
  let words = { forward: "FORWARD", left: "TURN LEFT", right: "TURN RIGHT",
                backward: "MOVE BACKWARDS", stop: "STOP" }[d.action] || d.action;
  if (d.stale) words += d.reason ? ` (stale: ${d.reason})` : " (stale)";
  action.textContent = words;
  action.className = `action ${d.action}`;
  // REP 103 signs, as cmd_vel: + turns left (the Direction's angle_deg is + right)
  const steer = -d.angle_deg;
  const side = steer > 0.05 ? " left" : steer < -0.05 ? " right" : "";
  $("angle").textContent = (steer >= 0 ? "+" : "") + steer.toFixed(1) + side;
  $("backward").textContent = d.backward.toFixed(2) + (d.backward > 0.65 ? " (> 0.65)" : "");
  $("windows").textContent =
    `${d.left_pct.toFixed(1)} / ${d.center_pct.toFixed(1)} / ${d.right_pct.toFixed(1)} %`;
  $("latency").textContent = d.latency_ms.toFixed(0);
  $("robot").textContent = d.robot;
}

function onDirection(d) {
  directions += 1;
  document.body.dataset.directions = String(directions);
  $("directions").textContent = String(directions);
  history.push(d);
  const tEnd = d.t;
  while (history.length && history[0].t < tEnd - WINDOW_S) history.shift();
  showDecision(d);
  drawPlot();
}

function listenDirections() {
  const source = new EventSource("events");
  source.addEventListener("direction", (ev) => onDirection(JSON.parse(ev.data)));
  source.onerror = () => setConnection(false, "reconnecting…");
}

// -------------------------------------------------------------------- plot
function drawPlot() {
  const canvas = $("plot");
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height;
  const L = 48, R = 48, T = 10, B = 24;      // margins: axes labels left/right/bottom
  ctx.fillStyle = "#111";
  ctx.fillRect(0, 0, W, H);
  const tEnd = history.length ? history[history.length - 1].t : WINDOW_S;
  const t0 = tEnd - WINDOW_S;
  const x = (t) => L + ((t - t0) / WINDOW_S) * (W - L - R);
  const yAngle = (a) => T + ((30 - a) / 60) * (H - T - B);
  const yInd = (v) => T + (1 - v) * (H - T - B);
  ctx.font = "11px sans-serif";
  // grid and axes
  ctx.strokeStyle = "#333";
  ctx.fillStyle = "#aaa";
  ctx.lineWidth = 1;
  for (const a of [-30, -15, 0, 15, 30]) {
    ctx.beginPath(); ctx.moveTo(L, yAngle(a)); ctx.lineTo(W - R, yAngle(a)); ctx.stroke();
    const label = a > 0 ? `+${a} L` : a < 0 ? `${a} R` : "0";
    ctx.textAlign = "right"; ctx.fillText(label, L - 6, yAngle(a) + 4);
  }
  for (const v of [0, 0.5, 1]) {
    ctx.textAlign = "left"; ctx.fillText(v.toFixed(1), W - R + 6, yInd(v) + 4);
  }
  for (let s = 0; s <= WINDOW_S; s += 5) {
    ctx.textAlign = "center";
    ctx.fillText(`${s - WINDOW_S} s`, x(t0 + s), H - 6);
  }
  // backwards threshold
  ctx.setLineDash([4, 4]);
  ctx.strokeStyle = "#eb3c3c";
  ctx.beginPath(); ctx.moveTo(L, yInd(0.65)); ctx.lineTo(W - R, yInd(0.65)); ctx.stroke();
  ctx.setLineDash([]);
  const line = (colour, y) => {
    ctx.strokeStyle = colour; ctx.lineWidth = 2; ctx.beginPath();
    history.forEach((d, i) => (i ? ctx.lineTo(x(d.t), y(d)) : ctx.moveTo(x(d.t), y(d))));
    ctx.stroke();
  };
  line("#4aa3ff", (d) => yAngle(-d.angle_deg));       // REP 103: + left
  line("#f0a030", (d) => yInd(d.backward));
  // stale decisions as red ticks
  ctx.fillStyle = "#eb3c3c";
  for (const d of history) if (d.stale) ctx.fillRect(x(d.t) - 1, T, 2, 6);
  ctx.textAlign = "left";
  ctx.fillStyle = "#4aa3ff"; ctx.fillText("steer (+ left)", L + 6, T + 12);
  ctx.fillStyle = "#f0a030"; ctx.fillText("move backwards", L + 96, T + 12);
}

async function loadState() {
  try {
    const r = await fetch("state.json", { cache: "no-store" });
    const s = await r.json();
    $("robot").textContent = s.robot;
    for (const d of s.history) history.push(d);
    if (s.direction) showDecision(s.direction);
  } catch (err) {
    setConnection(false, "no server");
  }
  drawPlot();
}

loadState().then(() => {
  listenDirections();
  pumpFrames();
});
