// Pathway workspace (§4.7.3): frames in sequence order, their attention windows, labels, train, test.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const canvas = $("pw-canvas");
  const ctx = canvas.getContext("2d");
  const state = { index: 0, frame: null, image: null, selected: null, answers: {}, scale: 2, drag: null };

  function fitScale(frame) {
    return Math.max(0.5, Math.min(2, 640 / frame.width, 480 / frame.height));
  }

  function draw() {
    const frame = state.frame;
    if (!frame || !state.image) return;
    canvas.width = Math.round(frame.width * state.scale);
    canvas.height = Math.round(frame.height * state.scale);
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(state.image, 0, 0, canvas.width, canvas.height);
    ctx.font = "13px sans-serif";
    for (const w of frame.windows) {
      const [top, bottom, left, right] = w.box.map((v) => v * state.scale);
      const selected = w.window === state.selected;
      ctx.lineWidth = selected ? 3 : 1.5;
      ctx.strokeStyle = selected ? "#ff9800" : (w.label ? "#4caf50" : "#03a9f4");
      ctx.strokeRect(left, top, right - left, bottom - top);
      const answer = state.answers[w.window];
      const text = [w.label ? `label: ${w.label}` : null, answer ? `net: ${answer.predicted} ${answer.confidence.toFixed(2)}` : null]
        .filter(Boolean).join(" | ");
      if (text) {
        ctx.fillStyle = "rgba(0,0,0,.6)";
        ctx.fillRect(left, Math.max(0, top - 16), ctx.measureText(text).width + 6, 16);
        ctx.fillStyle = "#fff";
        ctx.fillText(text, left + 3, Math.max(12, top - 4));
      }
    }
    if (state.drag && state.drag.moved) {
      const d = state.drag;
      ctx.strokeStyle = "#ff5722"; ctx.setLineDash([4, 3]); ctx.lineWidth = 1.5;
      ctx.strokeRect(Math.min(d.x0, d.x1), Math.min(d.y0, d.y1), Math.abs(d.x1 - d.x0), Math.abs(d.y1 - d.y0));
      ctx.setLineDash([]);
    }
  }

  function listWindows() {
    const list = $("pw-windows");
    list.innerHTML = "";
    for (const w of state.frame.windows) {
      const item = document.createElement("li");
      item.dataset.window = w.window;
      item.className = w.window === state.selected ? "selected" : "";
      const answer = state.answers[w.window];
      item.textContent = `window ${w.window}` + (w.truth ? ` (simulator: ${w.truth})` : "") +
        (w.label ? ` – label: ${w.label}` : " – unlabelled") +
        (answer ? ` – predicted: ${answer.predicted} (${answer.confidence.toFixed(2)})` : "");
      item.addEventListener("click", () => select(w.window));
      list.appendChild(item);
    }
  }

  function select(window) {
    state.selected = window;
    $("pw-selected").textContent = window === null ? "–" : `${window} of frame ${state.index}`;
    $("pw-window").src = window === null ? "" : `/api/pathway/frames/${state.index}/windows/${window}.png?t=${Date.now()}`;
    const w = window === null ? null : state.frame.windows[window];
    if (w && w.label) $("pw-label").value = w.label;  // a window's own label; never overwrite what the teacher typed otherwise
    listWindows();
    draw();
  }

  async function load(index, keepAnswers = false) {
    const frame = await teach.api(`/api/pathway/frames/${index}`);
    const image = new Image();
    await new Promise((resolve, reject) => {
      image.onload = resolve; image.onerror = () => reject(new Error("the frame image did not load"));
      image.src = `/api/pathway/frames/${index}/image.png`;
    });
    if (!keepAnswers || index !== state.index) state.answers = {};
    Object.assign(state, { index, frame, image, scale: fitScale(frame) });
    $("pw-where").textContent = `frame ${index} of ${frame.n_frames - 1} (${frame.source}` +
      (frame.sequence >= 0 ? `, sequence ${frame.sequence}, t=${frame.t}` : "") + ")";
    $("pw-goto").value = index;
    select(frame.windows.length ? Math.min(state.selected ?? 0, frame.windows.length - 1) : null);
  }

  function showAccuracy(accuracy, summary) {
    const body = $("pw-accuracy").querySelector("tbody");
    body.innerHTML = "";
    const classes = new Set([...Object.keys(accuracy.per_class), ...Object.keys(accuracy.before_learning)]);
    for (const name of [...classes].sort()) {
      const now = accuracy.per_class[name], before = accuracy.before_learning[name];
      const row = document.createElement("tr");
      row.dataset.class = name;
      const cells = [name, now ? now.labelled : 0, now ? `${now.correct} (${(100 * now.accuracy).toFixed(0)} %)` : "–",
        before && before.answered ? `${before.correct}/${before.answered}` : "–"];
      for (const value of cells) { const cell = document.createElement("td"); cell.textContent = value; row.appendChild(cell); }
      body.appendChild(row);
    }
    if (summary) $("pw-summary").textContent = summary;
  }

  async function refreshState() {
    const s = await teach.api("/api/pathway/state");
    $("pw-classes").innerHTML = s.classes.map((c) => `<option value="${c.replace(/"/g, "&quot;")}">`).join("");
    showAccuracy(s.accuracy, `${s.n_labels} labels, classes: ${s.classes.join(", ") || "none yet"}; ` +
      `${s.neurons} layer-2 neurons in use` + (s.accuracy.overall === null ? "" : `; accuracy on the labels: ${(100 * s.accuracy.overall).toFixed(1)} %`));
    return s;
  }

  async function teachSelected() {
    if (state.selected === null) throw new Error("select a window first (click it on the frame)");
    const label = $("pw-label").value.trim();
    if (!label) throw new Error("type or pick a label first");
    const result = await teach.api("/api/pathway/label", { body: { frame: state.index, window: state.selected, label } });
    teach.say(`learned window ${result.window} of frame ${result.frame} as “${result.label}”` +
      (result.before ? ` (the network said “${result.before.predicted}” before)` : ""));
    await load(state.index);
    await refreshState();
  }

  async function test() {
    const result = await teach.api(`/api/pathway/test/${state.index}`, { method: "POST" });
    state.answers = {};
    for (const w of result.frame.windows) state.answers[w.window] = { predicted: w.predicted, confidence: w.confidence };
    await load(state.index, true);
    showAccuracy(result.accuracy);
    teach.say(`tested frame ${state.index}`);
  }

  async function train() {
    await teach.api("/api/pathway/train", { body: { epochs: 1 } });
    const job = await teach.follow("pathway", $("pw-job"));
    teach.say(`training ${job.state}`, job.state === "failed");
    await refreshState();
  }

  function position(event) {
    const rect = canvas.getBoundingClientRect();
    return { x: event.clientX - rect.left, y: event.clientY - rect.top };
  }

  canvas.addEventListener("mousedown", (event) => {
    const p = position(event);
    state.drag = { x0: p.x, y0: p.y, x1: p.x, y1: p.y, moved: false };
  });
  canvas.addEventListener("mousemove", (event) => {
    if (!state.drag) return;
    const p = position(event);
    Object.assign(state.drag, { x1: p.x, y1: p.y });
    state.drag.moved = Math.abs(p.x - state.drag.x0) + Math.abs(p.y - state.drag.y0) > 6;
    draw();
  });
  canvas.addEventListener("mouseup", () => teach.guard(async () => {
    const d = state.drag; state.drag = null;
    if (!d) return;
    const s = state.scale;
    if (!d.moved) {  // a click: select the smallest window under it
      const hits = state.frame.windows.filter((w) => d.x0 >= w.box[2] * s && d.x0 <= w.box[3] * s && d.y0 >= w.box[0] * s && d.y0 <= w.box[1] * s);
      hits.sort((a, b) => (a.box[1] - a.box[0]) * (a.box[3] - a.box[2]) - (b.box[1] - b.box[0]) * (b.box[3] - b.box[2]));
      if (hits.length) select(hits[0].window);
      return;
    }
    const box = [Math.min(d.y0, d.y1) / s, Math.max(d.y0, d.y1) / s, Math.min(d.x0, d.x1) / s, Math.max(d.x0, d.x1) / s];
    const frame = await teach.api(`/api/pathway/frames/${state.index}/windows`, { body: { box } });
    state.selected = frame.windows.length - 1;
    await load(state.index);
  }));

  $("pw-prev").addEventListener("click", () => teach.guard(() => load(Math.max(0, state.index - 1))));
  $("pw-next").addEventListener("click", () => teach.guard(() => load(Math.min(state.frame.n_frames - 1, state.index + 1))));
  $("pw-goto").addEventListener("change", () => teach.guard(() => load(Number($("pw-goto").value))));
  $("pw-teach").addEventListener("click", () => teach.guard(teachSelected));
  $("pw-label").addEventListener("keydown", (event) => { if (event.key === "Enter") teach.guard(teachSelected); });
  $("pw-test").addEventListener("click", () => teach.guard(test));
  $("pw-train").addEventListener("click", () => teach.guard(train));
  $("pw-cancel").addEventListener("click", () => teach.guard(() => teach.api("/api/pathway/job/cancel", { method: "POST" })));
  $("pw-upload").addEventListener("change", () => teach.guard(async () => {
    const file = $("pw-upload").files[0];
    if (!file) return;
    const frame = await teach.api("/api/pathway/upload", { body: file, contentType: file.type || "application/octet-stream" });
    teach.say(`added your image as frame ${frame.index}: drag on it to draw windows`);
    await load(frame.index);
  }));

  teach.guard(async () => {
    if (!(await teach.mounted).includes("pathway")) return;
    teach.say("loading the scenes…");
    const s = await teach.api("/api/pathway/state");
    if (s.n_frames === 0) { teach.say(s.notice || "no frames: upload an image", true); return; }
    await load(0);
    await refreshState();
    teach.say(s.notice || "ready", Boolean(s.notice));
  });
})();
