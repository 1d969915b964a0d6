// Where-What workspace: train on the paper task, pick a stimulus or upload an image, and ask the network
// in one of its three attention modes; the answer is drawn on the image and as maps.
"use strict";

(() => {
  const section = document.getElementById("wwn");
  section.innerHTML = `
  <div class="toolbar">
    <label>epochs <input id="wwn-epochs" type="number" min="1" max="30" value="5" size="3"></label>
    <label><input id="wwn-fresh" type="checkbox"> from scratch</label>
    <button id="wwn-train">Train on the paper task</button>
    <button id="wwn-cancel">Cancel job</button>
    <span id="wwn-job" class="job"></span>
  </div>
  <p id="wwn-network">Network: –</p>
  <div class="toolbar">
    <button id="wwn-prev">&larr;</button>
    <label>test stimulus <input id="wwn-stimulus" type="number" min="0" value="0" size="5"></label>
    <span id="wwn-count"></span>
    <button id="wwn-next">&rarr;</button>
    <button id="wwn-use-upload" disabled>Use my image</button>
    <label class="upload">Upload an image <input id="wwn-upload" type="file" accept="image/*"></label>
  </div>
  <p class="hint">Test stimuli: the five objects at every position on the held-out photographs.
    An uploaded image is made grey, cropped to its central square and resized to 40&times;40 pixels with
    scikit-image: what the network sees, and what is shown here.</p>
  <div class="toolbar" id="wwn-modes">
    <label><input type="radio" name="wwn-mode" value="free" checked> free viewing</label>
    <label><input type="radio" name="wwn-mode" value="position"> position given (click the image)</label>
    <label><input type="radio" name="wwn-mode" value="type"> type given</label>
    <select id="wwn-type"></select>
  </div>
  <div class="split">
    <div class="stage">
      <canvas id="wwn-canvas" width="320" height="320"></canvas>
      <p class="hint">Click the image: position given, at the nearest of the network's 20&times;20 positions.<br>
        <span style="color:#e08a00">&#9632;</span> attended location (PM's answer: the object window)
        <span style="color:#2a7fff">&#9632;</span> winning V2 neuron's window
        <span style="color:#2bb24c">&#9632;</span> the object (test stimuli)
        <span style="color:#d22">+</span> your click</p>
    </div>
    <div class="side">
      <p id="wwn-result">–</p>
      <div id="wwn-maps" class="maps"></div>
    </div>
  </div>`;

  const $ = (id) => document.getElementById(id);
  const canvas = $("wwn-canvas");
  const view = { image: "stimulus", stimulus: 0, mode: "free", click: null, type: 0 };
  let info = null;      // the workspace's state
  let picture = null;   // the current image, loaded
  let answer = null;    // the last answer
  let asked = 0;        // the latest query's number: older answers are dropped

  const mapFigures = [
    ["weights", "winning V2 neuron's bottom-up weights (21×21)", 6],
    ["v2", "V2 pre-response (max over depth, 20×20)", 6],
    ["pp", "PP pre-response (20×20)", 6],
    ["it", "IT pre-response (20×20)", 6],
    ["pm", "PM (where) pre-response (20×20)", 6],
    ["tm", "TM (what) pre-response", 24],
  ];
  $("wwn-maps").innerHTML = mapFigures.map(([key, caption]) =>
    `<figure><canvas id="wwn-map-${key}" width="120" height="120"></canvas><figcaption>${caption}</figcaption></figure>`).join("");

  const percent = (v) => `${(100 * v).toFixed(1)} %`;

  function showNetwork() {
    const box = $("wwn-network");
    if (!info.trained) {
      box.textContent = `Network: not trained yet. Train it on the paper task (${info.default_epochs} epochs take about ` +
        `half a minute), then ask it.`;
      return;
    }
    const s = info.scores;
    const scores = s ? ` Held-out backgrounds (${info.n_stimuli} test stimuli): free viewing ` +
      `${percent(s.free.recognition)} recognised, ${s.free.position_error_px.toFixed(2)} px position error; ` +
      `position given ${percent(s.position_given.recognition)} recognised; type given ` +
      `${s.type_given.position_error_px.toFixed(2)} px. (Dissertation, 30 epochs: 95 %, 1.1 px.)` : " Not tested yet.";
    const epochs = info.epochs_trained.toFixed(info.epochs_trained % 1 ? 2 : 0);
    box.textContent = `Network: ${epochs} epoch${epochs === "1" ? "" : "s"} of the paper task ` +
      `(${info.samples_seen} presentations).${scores}`;
  }

  async function loadState() {
    info = await teach.api("/api/wwn/state");
    $("wwn-count").textContent = `of 0–${info.n_stimuli - 1}`;
    $("wwn-stimulus").max = info.n_stimuli - 1;
    const select = $("wwn-type");
    if (!select.options.length) select.innerHTML = info.types.map((name, t) => `<option value="${t}">${name}</option>`).join("");
    $("wwn-map-tm").nextElementSibling.textContent = `TM (what) pre-response: ${info.types.join(", ")}`;
    $("wwn-use-upload").disabled = !info.upload;
    $("wwn-epochs").value = $("wwn-epochs").value || info.default_epochs;
    showNetwork();
  }

  function imageUrl() {
    return view.image === "upload" ? `/api/wwn/upload/image.png?t=${Date.now()}` : `/api/wwn/stimuli/${view.stimulus}/image.png`;
  }

  function loadPicture() {
    return new Promise((resolve, reject) => {
      const image = new Image();
      image.onload = () => { picture = image; resolve(); };
      image.onerror = () => reject(new Error("the image could not be loaded"));
      image.src = imageUrl();
    });
  }

  function rect(ctx, [top, left, bottom, right], scale, colour, dash = []) {
    ctx.strokeStyle = colour;
    ctx.setLineDash(dash);
    ctx.lineWidth = 2;
    ctx.strokeRect(left * scale + 1, top * scale + 1, (right - left) * scale - 2, (bottom - top) * scale - 2);
    ctx.setLineDash([]);
  }

  function draw() {
    const ctx = canvas.getContext("2d");
    const size = info ? info.input_size : 40, scale = canvas.width / size, s = info ? info.object_size : 21;
    ctx.imageSmoothingEnabled = false;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    if (picture) ctx.drawImage(picture, 0, 0, canvas.width, canvas.height);
    if (!answer) return;
    if (answer.truth) {
      const [r, c] = answer.truth.position;
      rect(ctx, [r, c, r + s, c + s], scale, "#2bb24c", [6, 4]);
    }
    const [vr, vc] = answer.v2_winner.position;
    rect(ctx, [vr, vc, vr + s, vc + s], scale, "#2a7fff", [2, 3]);
    rect(ctx, answer.attended.box, scale, "#e08a00");
    const [ar, ac] = answer.attended.position;
    const cx = (ac + s / 2) * scale, cy = (ar + s / 2) * scale;
    ctx.fillStyle = "#e08a00";
    ctx.beginPath(); ctx.arc(cx, cy, 4, 0, 2 * Math.PI); ctx.fill();
    if (answer.given.click) {
      const [x, y] = answer.given.click;
      ctx.strokeStyle = "#d22"; ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(x * scale - 7, y * scale); ctx.lineTo(x * scale + 7, y * scale);
      ctx.moveTo(x * scale, y * scale - 7); ctx.lineTo(x * scale, y * scale + 7);
      ctx.stroke();
    }
  }

  function showAnswer() {
    const a = answer;
    const [r, c] = a.attended.position;
    const mode = a.mode === "position" ? `Position given (${a.given.position.join(", ")})` :
      a.mode === "type" ? `Type given (${a.given.type_name})` : "Free viewing";
    const truth = a.truth ? ` The stimulus: a ${a.truth.type_name} at (${a.truth.position.join(", ")}).` : " (your image)";
    const [vr, vc] = a.v2_winner.position;
    $("wwn-result").innerHTML = "";
    const line = document.createElement("span");
    line.textContent = `${mode}: recognised ${a.type_name}; attended location `;
    const where = document.createElement("b");
    where.id = "wwn-attended";
    where.textContent = `row ${r}, col ${c}`;
    where.dataset.position = `${r},${c}`;
    where.dataset.mode = a.mode;
    where.dataset.stimulus = a.image === "stimulus" ? String(a.stimulus) : "upload";
    const rest = document.createElement("span");
    rest.textContent = ` (the object window's top-left corner). Winning V2 neuron ${a.v2_winner.neuron} at ` +
      `(${vr}, ${vc}), depth ${a.v2_winner.depth}.${truth} Answered in ${(1000 * a.seconds).toFixed(1)} ms.`;
    $("wwn-result").append(line, where, rest);
    teach.drawMap($("wwn-map-weights"), a.v2_winner.weights, 6);
    for (const key of ["v2", "pp", "it", "pm"]) teach.drawMap($(`wwn-map-${key}`), a.maps[key], 6);
    teach.drawMap($("wwn-map-tm"), [a.maps.tm], 24);
    draw();
  }

  async function ask() {
    const number = ++asked;
    if (!info.trained) { answer = null; draw(); $("wwn-result").textContent = "Train the network first."; return; }
    if (view.mode === "position" && !view.click) { $("wwn-result").textContent = "Click the image: position given."; return; }
    const body = { image: view.image, stimulus: view.stimulus, mode: view.mode };
    if (view.mode === "position") body.click = view.click;
    if (view.mode === "type") body.type = view.type;
    const result = await teach.api("/api/wwn/attend", { body });
    if (number !== asked) return;
    answer = result;
    showAnswer();
  }

  async function show() {
    answer = null;
    await loadPicture();
    draw();
    await ask();
  }

  function setMode(mode) {
    view.mode = mode;
    section.querySelector(`input[name=wwn-mode][value=${mode}]`).checked = true;
  }

  function goTo(index) {
    const n = info.n_stimuli;
    view.image = "stimulus";
    view.stimulus = ((Number(index) % n) + n) % n;
    $("wwn-stimulus").value = view.stimulus;
    return teach.guard(show);
  }

  $("wwn-prev").addEventListener("click", () => goTo(view.stimulus - 1));
  $("wwn-next").addEventListener("click", () => goTo(view.stimulus + 1));
  $("wwn-stimulus").addEventListener("change", (e) => goTo(parseInt(e.target.value || "0", 10)));
  $("wwn-stimulus").addEventListener("keydown", (e) => { if (e.key === "Enter") goTo(parseInt(e.target.value || "0", 10)); });
  $("wwn-use-upload").addEventListener("click", () => { view.image = "upload"; teach.guard(show); });

  section.querySelectorAll("input[name=wwn-mode]").forEach((radio) => radio.addEventListener("change", () => {
    view.mode = radio.value;
    teach.guard(ask);
  }));
  $("wwn-type").addEventListener("change", (e) => { view.type = Number(e.target.value); setMode("type"); teach.guard(ask); });

  canvas.addEventListener("click", (e) => {
    const bounds = canvas.getBoundingClientRect();
    const size = info ? info.input_size : 40;
    view.click = [(e.clientX - bounds.left) * size / bounds.width, (e.clientY - bounds.top) * size / bounds.height];
    setMode("position");
    teach.guard(ask);
  });

  $("wwn-upload").addEventListener("change", (e) => teach.guard(async () => {
    const file = e.target.files[0];
    if (!file) return;
    const result = await teach.api("/api/wwn/upload", { body: file, contentType: file.type || "application/octet-stream" });
    teach.say(`Uploaded a ${result.width}×${result.height} image: its central ${result.cropped}×${result.cropped} ` +
      `square, resized to ${result.size}×${result.size}.`);
    e.target.value = "";
    await loadState();
    view.image = "upload";
    await show();
  }));

  $("wwn-train").addEventListener("click", () => teach.guard(async () => {
    const epochs = parseInt($("wwn-epochs").value || "0", 10);
    await teach.api("/api/wwn/train", { body: { epochs, fresh: $("wwn-fresh").checked } });
    teach.say(`Training ${epochs} epochs of the paper task…`);
    const job = await teach.follow("wwn", $("wwn-job"), (j) => {
      if (j.state === "running" && j.done === j.total) $("wwn-job").textContent += " – testing on held-out backgrounds";
    });
    await loadState();
    teach.say(job.state === "done" ? `Trained ${epochs} epochs in ${job.seconds.toFixed(1)} s.` :
      job.state === "cancelled" ? `Cancelled: ${job.result ? job.result.epochs : 0} whole epochs kept.` :
      `Training failed: ${job.error}`, job.state === "failed");
    await ask();
  }));
  $("wwn-cancel").addEventListener("click", () => teach.guard(() => teach.api("/api/wwn/job/cancel", { body: {} })));

  let started = false;
  async function start() {
    if (started) return;
    started = true;
    await loadState();
    if (info.job && info.job.state === "running") teach.follow("wwn", $("wwn-job")).then(loadState);
    await show();
  }
  document.addEventListener("teach:tab", (e) => { if (e.detail === "wwn") teach.guard(start); });
  if (section.classList.contains("active")) teach.guard(start);
})();
