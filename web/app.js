// The panoloc web companion: one WebSocket to the daemon's gateway (docs/web.md), requests and
// events in the JSON mapping of proto/api.proto.
"use strict";

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.hash.slice(1)).get("token") || "";
let readOnly = false;  // the session was opened with the watch token
const COLORS = ["#1565c0", "#2e7d32", "#6a1b9a", "#ef6c00", "#00838f", "#ad1457", "#5d4037"];

let ws = null;
let nextId = 1;
const pending = new Map();  // request id -> {resolve, reject}
let spots = [];
let targets = [];
let pose = null;
let particles = [];  // a sample of MCL's particles (ParticlesEvent), empty without MCL
let particlesTotal = 0;
let activeGoal = 0;
const history = new Map();  // spot name -> [{t, bearing, snr}]
const HISTORY = 300;

function request(body) {
  return new Promise((resolve, reject) => {
    if (!ws || ws.readyState !== WebSocket.OPEN) {
      reject(new Error("not connected"));
      return;
    }
    const id = nextId++;
    pending.set(id, { resolve, reject });
    ws.send(JSON.stringify(Object.assign({ id }, body)));
  });
}

function say(text) { $("message").textContent = text || ""; }

// Sends a request; a refusal is shown on the page and rejects.
async function call(body) {
  const reply = await request(body);
  if (reply.status.code !== "OK") {
    say(reply.status.code + ": " + reply.status.message);
    throw new Error(reply.status.message);
  }
  say("");
  return reply;
}

function connect() {
  const url = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws" +
              (token ? "?token=" + encodeURIComponent(token) : "");
  ws = new WebSocket(url);
  ws.onopen = async () => {
    $("connection").textContent = "connected";
    $("connection").className = "badge ok";
    const hello = await call({ hello: { api_major: 1, client_name: "panoloc-web" } });
    $("daemon").textContent = "panolocd " + hello.hello.daemon_version + ", instance " +
                              hello.hello.daemon_instance_id;
    // A watch token opens a session that may only watch: the actions would be refused.
    readOnly = Boolean(hello.hello.read_only);
    for (const el of $("controls").querySelectorAll("button, input, select")) {
      el.disabled = readOnly || (el.id === "cancel" && !activeGoal);
    }
    if (readOnly) $("daemon").textContent += " (watch only: this token cannot change anything)";
    await call({ subscribe: { topics: ["BEARING", "POSE", "STATE", "GOALS", "PARTICLES"] } });
    await refresh();
  };
  ws.onclose = () => {
    $("connection").textContent = "disconnected (retrying)";
    $("connection").className = "badge bad";
    for (const p of pending.values()) p.reject(new Error("connection lost"));
    pending.clear();
    setTimeout(connect, 2000);
  };
  ws.onmessage = (m) => {
    const env = JSON.parse(m.data);
    if (env.reply) {
      const p = pending.get(env.reply.id);
      if (p) {
        pending.delete(env.reply.id);
        p.resolve(env.reply);
      } else if (env.reply.status.code !== "OK") {
        say(env.reply.status.code + ": " + env.reply.status.message);
      }
    } else if (env.event) {
      onEvent(env.event);
    }
  };
}

async function refresh() {
  const [status, s, t] = await Promise.all([
    call({ get_status: {} }), call({ list_spots: {} }), call({ list_targets: {} })]);
  showStatus(status.get_status);
  // An empty list may come without its body.
  spots = (s.spots && s.spots.spots) || [];
  targets = (t.targets && t.targets.targets) || [];
  showLists();
  draw();
}

function showStatus(st) {
  $("state").textContent = "state: " + st.state.replace("ENGINE_STATE_", "").toLowerCase() +
                           (st.calibrated ? "" : " (not calibrated)");
  if (st.pose) pose = st.pose;
  activeGoal = st.active_goal_id;
  $("cancel").disabled = readOnly || !activeGoal;
  showPose();
}

function showLists() {
  $("spots").innerHTML = "";
  for (const s of spots) {
    const li = document.createElement("li");
    li.textContent = `${s.name} (${s.x_m.toFixed(2)}, ${s.y_m.toFixed(2)}) m, self confidence ` +
                     s.self_confidence.toFixed(3);
    $("spots").appendChild(li);
  }
  $("targets").innerHTML = "";
  for (const t of targets) {
    const li = document.createElement("li");
    li.textContent = t.name + (t.pose && t.pose.valid ?
        ` (${t.pose.x_m.toFixed(2)}, ${t.pose.y_m.toFixed(2)}) m` : "");
    $("targets").appendChild(li);
  }
  const sel = $("goto-name");
  const keep = sel.value;
  sel.innerHTML = "";
  for (const [kind, list] of [["target", targets], ["spot", spots]]) {
    for (const x of list) {
      const o = document.createElement("option");
      o.value = x.name;
      o.textContent = `${x.name} (${kind})`;
      sel.appendChild(o);
    }
  }
  if ([...sel.options].some((o) => o.value === keep)) sel.value = keep;
  showModelChoices();
}

// The spot model picture (GET /api/spot.png?name=, a PNG the gateway draws from the model).
function showModelChoices() {
  const sel = $("model-spot");
  const keep = sel.value;
  sel.innerHTML = "";
  for (const s of spots) {
    const o = document.createElement("option");
    o.value = s.name;
    o.textContent = s.name;
    sel.appendChild(o);
  }
  if ([...sel.options].some((o) => o.value === keep)) sel.value = keep;
  showModel();
}

function showModel() {
  const name = $("model-spot").value;
  const img = $("spot-model");
  const spot = spots.find((s) => s.name === name);
  if (!spot) {
    img.removeAttribute("src");
    delete img.dataset.spot;
    $("model-caption").textContent = "no spot learned yet";
    return;
  }
  // The creation time makes a relearned spot's picture a new URL.
  const src = "api/spot.png?name=" + encodeURIComponent(name) + "&v=" + spot.created_time_us +
              (token ? "&token=" + encodeURIComponent(token) : "");
  if (img.getAttribute("src") === src) return;
  img.onload = () => {
    img.dataset.spot = name;
    $("model-caption").textContent = `'${name}' at (${spot.x_m.toFixed(2)}, ` +
        `${spot.y_m.toFixed(2)}) m, reference ${spot.heading_reference_deg.toFixed(1)}°, self ` +
        `confidence ${spot.self_confidence.toFixed(3)}`;
  };
  img.onerror = () => {
    delete img.dataset.spot;
    $("model-caption").textContent = `cannot show the model of '${name}'`;
  };
  img.src = src;
}
$("model-spot").onchange = showModel;

function showPose() {
  if (!pose || !pose.valid) {
    $("pose").textContent = "no position estimate";
    return;
  }
  $("pose").textContent = `x ${pose.x_m.toFixed(2)} m, y ${pose.y_m.toFixed(2)} m ` +
      `(±${pose.position_std_m.toFixed(2)} m), heading ${pose.heading_deg.toFixed(1)}° ` +
      `[${pose.method}]`;
}

function onEvent(e) {
  if (e.pose) {
    pose = e.pose.pose;
    if (pose.method !== "mcl") particles = [];
    showPose();
    scheduleDraw();
  } else if (e.particles) {
    particles = e.particles.particles || [];
    particlesTotal = e.particles.total;
    // How many particles the map shows (read by the page test).
    $("map").dataset.particles = particles.length;
    $("particles").textContent = particles.length ?
        `${particles.length} of ${particlesTotal} particles shown` : "";
    scheduleDraw();
  } else if (e.bearing) {
    for (const b of e.bearing.spots) {
      if (!b.matched) continue;
      let h = history.get(b.spot_name);
      if (!h) history.set(b.spot_name, (h = []));
      h.push({ t: e.time_s, bearing: b.refined_bearing_deg || b.bearing_deg, snr: b.snr });
      if (h.length > HISTORY) h.shift();
    }
    scheduleDraw();
  } else if (e.state) {
    $("state").textContent = "state: " + e.state.state.replace("ENGINE_STATE_", "").toLowerCase();
  } else if (e.goal_progress) {
    const p = e.goal_progress;
    activeGoal = p.goal_id;
    $("cancel").disabled = readOnly;
    $("progress").value = p.fraction;
    // How many progress events the current goal has shown (read by the page test).
    $("progress").dataset.events = Number($("progress").dataset.events || 0) + 1;
    let text = `goal ${p.goal_id}: ${p.phase} ${Math.round(100 * p.fraction)}%`;
    if (p.kind === "GO_TO") text += `, distance ${p.distance_m.toFixed(2)} m`;
    $("progress-text").textContent = text;
  } else if (e.goal_result) {
    const g = e.goal_result;
    if (g.goal_id === activeGoal) activeGoal = 0;
    $("cancel").disabled = readOnly || !activeGoal;
    if (g.state === "SUCCEEDED") $("progress").value = 1;
    $("progress-text").textContent = `goal ${g.goal_id}: finished`;
    $("result").textContent = `goal ${g.goal_id} ${g.kind.toLowerCase()}` +
        (g.name ? ` '${g.name}'` : "") + `: ${g.state}` + (g.reason ? ` (${g.reason})` : "");
    $("result").className = g.state;
    $("result").dataset.state = g.state;
    $("result").dataset.goal = g.goal_id;
    refresh().catch(() => {});
  }
}

let drawQueued = false;
function scheduleDraw() {
  if (drawQueued) return;
  drawQueued = true;
  requestAnimationFrame(() => {
    drawQueued = false;
    draw();
  });
}

function draw() {
  drawMap();
  drawPlots();
}

function drawMap() {
  const c = $("map");
  const g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const pts = spots.map((s) => [s.x_m, s.y_m]);
  for (const t of targets) if (t.pose && t.pose.valid) pts.push([t.pose.x_m, t.pose.y_m]);
  if (pose && pose.valid) pts.push([pose.x_m, pose.y_m]);
  for (const p of particles) pts.push([p.x_m, p.y_m]);
  if (pts.length === 0) pts.push([0, 0]);
  let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
  for (const [x, y] of pts) {
    x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
  }
  const span = Math.max(x1 - x0, y1 - y0, 1) * 1.3;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const scale = c.width / span;
  const X = (x) => c.width / 2 + (x - cx) * scale;
  const Y = (y) => c.height / 2 - (y - cy) * scale;
  // A metre grid.
  g.strokeStyle = "#e3e3e3";
  g.lineWidth = 1;
  for (let gx = Math.floor(cx - span / 2); gx <= cx + span / 2; gx++) {
    g.beginPath(); g.moveTo(X(gx), 0); g.lineTo(X(gx), c.height); g.stroke();
  }
  for (let gy = Math.floor(cy - span / 2); gy <= cy + span / 2; gy++) {
    g.beginPath(); g.moveTo(0, Y(gy)); g.lineTo(c.width, Y(gy)); g.stroke();
  }
  // The particles: a dot each, darker for a heavier one, with a tick along its heading.
  let wmax = 0;
  for (const p of particles) wmax = Math.max(wmax, p.weight);
  for (const p of particles) {
    const a = wmax > 0 ? 0.25 + 0.75 * (p.weight / wmax) : 0.5;
    const px = X(p.x_m), py = Y(p.y_m), h = (p.heading_deg * Math.PI) / 180;
    g.strokeStyle = g.fillStyle = `rgba(106, 27, 154, ${a.toFixed(2)})`;
    g.fillRect(px - 1.5, py - 1.5, 3, 3);
    g.beginPath(); g.moveTo(px, py); g.lineTo(px + 6 * Math.cos(h), py - 6 * Math.sin(h));
    g.stroke();
  }
  g.font = "12px sans-serif";
  for (const s of spots) {
    g.fillStyle = "#1565c0";
    g.beginPath(); g.arc(X(s.x_m), Y(s.y_m), 6, 0, 2 * Math.PI); g.fill();
    g.fillText(s.name, X(s.x_m) + 8, Y(s.y_m) - 6);
  }
  for (const t of targets) {
    if (!t.pose || !t.pose.valid) continue;
    g.fillStyle = "#ef6c00";
    g.fillRect(X(t.pose.x_m) - 5, Y(t.pose.y_m) - 5, 10, 10);
    g.fillText(t.name, X(t.pose.x_m) + 8, Y(t.pose.y_m) + 14);
  }
  if (pose && pose.valid) {
    const px = X(pose.x_m), py = Y(pose.y_m), h = (pose.heading_deg * Math.PI) / 180;
    g.strokeStyle = "#c6282866";
    g.fillStyle = "#c6282822";
    g.beginPath(); g.arc(px, py, Math.max(3, pose.position_std_m * scale), 0, 2 * Math.PI);
    g.fill(); g.stroke();
    g.fillStyle = "#c62828";
    g.beginPath();
    g.moveTo(px + 14 * Math.cos(h), py - 14 * Math.sin(h));
    g.lineTo(px + 7 * Math.cos(h + 2.4), py - 7 * Math.sin(h + 2.4));
    g.lineTo(px + 7 * Math.cos(h - 2.4), py - 7 * Math.sin(h - 2.4));
    g.closePath(); g.fill();
  }
}

function drawPlots() {
  const names = [...history.keys()].sort();
  const plot = (canvas, key, lo, hi, label) => {
    const g = canvas.getContext("2d");
    g.clearRect(0, 0, canvas.width, canvas.height);
    g.fillStyle = "#666";
    g.font = "11px sans-serif";
    g.fillText(`${label} (${lo} to ${hi})`, 4, 12);
    names.forEach((name, i) => {
      const h = history.get(name);
      g.strokeStyle = COLORS[i % COLORS.length];
      g.beginPath();
      h.forEach((p, k) => {
        const x = (k / (HISTORY - 1)) * canvas.width;
        const v = Math.min(hi, Math.max(lo, p[key]));
        const y = canvas.height - ((v - lo) / (hi - lo)) * (canvas.height - 16);
        if (k === 0 || (key === "bearing" && Math.abs(p[key] - h[k - 1][key]) > 180)) g.moveTo(x, y);
        else g.lineTo(x, y);
      });
      g.stroke();
    });
  };
  plot($("bearing-plot"), "bearing", -180, 180, "bearing, degrees");
  let maxSnr = 2;
  for (const h of history.values()) for (const p of h) maxSnr = Math.max(maxSnr, p.snr);
  plot($("snr-plot"), "snr", 1, Math.ceil(maxSnr), "SNR");
  $("plot-legend").innerHTML = names.map((n, i) =>
      `<span style="color:${COLORS[i % COLORS.length]}">■</span> ${n}`).join(" ");
}

function startedGoal(reply, what) {
  activeGoal = reply.start_goal.goal_id;
  $("cancel").disabled = false;
  $("progress").value = 0;
  $("progress").dataset.events = 0;
  $("progress-text").textContent = `goal ${activeGoal}: ${what} accepted`;
  $("result").textContent = "";
  $("result").className = "";
  delete $("result").dataset.state;
}

$("calibrate").onclick = async () => {
  startedGoal(await call({ start_goal: { calibrate: {} } }), "calibrate");
};
$("learn").onclick = async () => {
  const name = $("learn-name").value.trim();
  const goal = { name };
  const x = $("learn-x").value.trim(), y = $("learn-y").value.trim();
  if (x !== "" && y !== "") goal.position = { x_m: Number(x), y_m: Number(y) };
  startedGoal(await call({ start_goal: { learn_spot: goal } }), `learn '${name}'`);
};
$("memorize").onclick = async () => {
  const name = $("target-name").value.trim();
  $("progress-text").textContent = `memorizing '${name}'…`;
  await call({ memorize_target: { name, overwrite: $("overwrite").checked } });
  $("progress-text").textContent = `memorized '${name}'`;
  await refresh();
};
$("goto").onclick = async () => {
  const name = $("goto-name").value;
  startedGoal(await call({ start_goal: { go_to: { name } } }), `go to '${name}'`);
};
$("cancel").onclick = async () => {
  if (activeGoal) await call({ cancel_goal: { goal_id: activeGoal } });
};

setInterval(() => {
  if (ws && ws.readyState === WebSocket.OPEN) {
    call({ get_status: {} }).then((r) => showStatus(r.get_status)).catch(() => {});
  }
}, 1000);

connect();
