// Navigation workspace (Fig. 2.12): the road view with the six attention windows, rewards, headings, drives.
"use strict";

(() => {
  const section = document.getElementById("navigation");
  const SCALE = 4;
  section.innerHTML = `
  <div class="toolbar">
    <label>track <input id="nav-seed" type="number" min="0" value="0" size="6"></label>
    <button id="nav-track">New track</button>
    <button id="nav-next">Next frame &rarr;</button>
    <button id="nav-next10">+10 frames</button>
    <span id="nav-where">frame –</span>
    <label>drive <input id="nav-steps" type="number" min="1" max="5000" value="300" size="5"> frames</label>
    <label><input id="nav-learn" type="checkbox"> learn from the ground truth</label>
    <button id="nav-drive">Drive</button>
    <button id="nav-stop">Stop</button>
    <span id="nav-job" class="job"></span>
  </div>
  <div class="split">
    <div class="stage">
      <canvas id="nav-canvas" width="640" height="320"></canvas>
      <img id="nav-stream" alt="the drive" width="640" height="320" hidden>
      <p class="hint">Click the desired path on the road to set the heading (the overt level learns it).
        Boxes: the attention windows (blue: left edge, orange: right edge); bars: the boundary type each attends to;
        red: your heading, green: the agent's, white: the teacher's.</p>
      <p id="nav-driver"></p>
    </div>
    <div class="side">
      <h3>Covert behaviour: boundary types attended to</h3>
      <table id="nav-windows" class="numbers"><thead></thead><tbody></tbody></table>
      <h3>Heading</h3>
      <p id="nav-heading"></p>
      <h3>Agent</h3>
      <p id="nav-agent"></p>
    </div>
  </div>`;

  const $ = (id) => document.getElementById(id);
  const canvas = $("nav-canvas");
  const ctx = canvas.getContext("2d");
  const state = { frame: null, image: null };
  const deg = (rad) => (rad * 180 / Math.PI).toFixed(1);
  const typeName = (a) => `a${a + 1}`;

  function line(heading, colour, length = 45) {
    const [cx, cy] = state.frame.car;
    ctx.strokeStyle = colour; ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.moveTo(cx * SCALE, cy * SCALE);
    ctx.lineTo((cx - length * Math.sin(heading)) * SCALE, (cy - length * Math.cos(heading)) * SCALE);
    ctx.stroke();
  }

  function draw() {
    const frame = state.frame;
    if (!frame || !state.image) return;
    canvas.width = frame.view.width * SCALE;
    canvas.height = frame.view.height * SCALE;
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(state.image, 0, 0, canvas.width, canvas.height);
    for (const w of frame.windows) {
      const [x0, y0, width, height] = w.box.map((v) => v * SCALE);
      const colour = w.side === "left" ? "#03a9f4" : "#ff9800";
      ctx.strokeStyle = colour; ctx.lineWidth = 1.5;
      ctx.strokeRect(x0 + 0.5, y0 + 0.5, width - 1, height - 1);
      ctx.fillStyle = colour;
      ctx.fillRect(w.attended_x * SCALE - 3, y0 + 4, 6, height - 8);
      ctx.font = "12px sans-serif";
      ctx.fillText(`${w.window}:${typeName(w.action)}`, w.attended_x * SCALE + 5, y0 + 14);
    }
    line(frame.heading.teacher, "#ffffff");
    if (frame.heading.agent !== null) line(frame.heading.agent, "#4caf50");
    if (frame.heading.clicked !== null) line(frame.heading.clicked, "#e91e63");
  }

  function table() {
    const frame = state.frame;
    const head = ["window", "attends to", ...Array.from({ length: frame.n_types }, (_, a) => `Q(${typeName(a)})`),
                  "road", "verdict"];
    $("nav-windows").tHead.innerHTML = `<tr>${head.map((h) => `<th>${h}</th>`).join("")}</tr>`;
    const body = $("nav-windows").tBodies[0];
    body.innerHTML = "";
    for (const w of frame.windows) {
      const row = document.createElement("tr");
      row.id = `nav-row-${w.window}`;
      const q = w.q_values.map((v, a) => `<td${a === w.action ? ' style="font-weight:bold;background:#fff3df"' : ""}>${v.toFixed(2)}</td>`).join("");
      row.innerHTML = `<td>${w.window} (${w.side}, state ${w.state})</td><td>${typeName(w.action)}</td>${q}` +
        `<td>${typeName(w.truth)}</td><td><button class="nav-reward" data-reward="1">+1 reward</button>` +
        `<button class="nav-reward" data-reward="-1">&minus;1 punish</button> ${w.verdicts.map((v) => (v > 0 ? "+" : "−")).join("")}</td>`;
      row.dataset.q = w.q_values.map((v) => v.toFixed(2)).join(" ");
      for (const button of row.querySelectorAll(".nav-reward")) {
        button.addEventListener("click", () => reward(w.window, Number(button.dataset.reward)));
      }
      body.appendChild(row);
    }
  }

  function summary() {
    const frame = state.frame, a = frame.agent;
    $("nav-where").textContent = `track ${frame.track_seed}, frame ${frame.t}${frame.over ? " (over: the next step restarts it)" : ""}`;
    $("nav-heading").textContent = `teacher ${deg(frame.heading.teacher)}°` +
      (frame.heading.clicked !== null ? `, yours ${deg(frame.heading.clicked)}°` : "") +
      (frame.heading.agent !== null ? `, agent ${deg(frame.heading.agent)}°` : ", agent: no heading learned yet");
    $("nav-agent").textContent = `${a.frames_seen} frames seen, states per window ${a.states.join(" / ")}, ` +
      `${a.rewards} rewards and ${a.punishments} punishments given, ${a.heading_prototypes} heading prototypes`;
    $("nav-driver").textContent = frame.driver === "agent" ? "Drive: the agent drives (its heading, the teacher's speed control)."
      : "Drive: the teacher drives (the agent has learned no heading yet; click a heading first).";
  }

  async function show(frame) {
    const image = new Image();
    await new Promise((resolve, reject) => {
      image.onload = resolve; image.onerror = () => reject(new Error("the frame image did not load"));
      image.src = `/api/navigation/frame.png?t=${frame.t}-${Date.now()}`;
    });
    Object.assign(state, { frame, image });
    draw(); table(); summary();
  }

  const load = () => teach.guard(async () => show(await teach.api("/api/navigation/frame")));

  async function reward(window, value) {
    await teach.guard(async () => {
      const answer = await teach.api("/api/navigation/reward", { body: { window, reward: value, t: state.frame.t } });
      teach.say(`window ${window}: ${value > 0 ? "rewarded" : "punished"} ${typeName(answer.action)}; ` +
        `Q ${answer.before[answer.action].toFixed(2)} → ${answer.after[answer.action].toFixed(2)}`);
      await show(answer.frame);
    });
  }

  canvas.addEventListener("click", (event) => teach.guard(async () => {
    const rect = canvas.getBoundingClientRect();
    const x = (event.clientX - rect.left) * (canvas.width / rect.width) / SCALE;
    const y = (event.clientY - rect.top) * (canvas.height / rect.height) / SCALE;
    const answer = await teach.api("/api/navigation/heading", { body: { x, y, t: state.frame.t } });
    teach.say(`heading ${deg(answer.heading)}° learned`);
    await show(answer.frame);
  }));

  const step = (frames) => teach.guard(async () => show(await teach.api("/api/navigation/step", { body: { frames } })));
  $("nav-next").addEventListener("click", () => step(1));
  $("nav-next10").addEventListener("click", () => step(10));
  $("nav-track").addEventListener("click", () => teach.guard(async () =>
    show(await teach.api("/api/navigation/track", { body: { seed: Number($("nav-seed").value) } }))));
  $("nav-stop").addEventListener("click", () => teach.guard(() => teach.api("/api/navigation/job/cancel", { body: {} })));
  $("nav-drive").addEventListener("click", () => teach.guard(async () => {
    await teach.api("/api/navigation/drive", { body: { steps: Number($("nav-steps").value), learn: $("nav-learn").checked } });
    const stream = $("nav-stream");
    stream.src = `/api/navigation/drive/stream?t=${Date.now()}`;
    stream.hidden = false; canvas.hidden = true;
    const job = await teach.follow("navigation", $("nav-job"));
    stream.hidden = true; canvas.hidden = false; stream.removeAttribute("src");
    if (job.result) teach.say(`drive: ${job.result.driver} drove ${job.result.frames} frames at ` +
      `${job.result.frames_per_second.toFixed(1)} frames/s, reward ${job.result.reward.toFixed(1)}`);
    await load();
  }));

  let loaded = false;
  document.addEventListener("teach:tab", (event) => {
    if (event.detail === "navigation" && !loaded) { loaded = true; load(); }
  });
})();
