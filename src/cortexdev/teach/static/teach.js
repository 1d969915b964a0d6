// Shared by the workspaces: requests, messages, tabs, job progress.
"use strict";

const teach = {
  // JSON request; throws Error(detail) on a 4xx/5xx so that callers show the server's message.
  async api(path, options = {}) {
    const init = { method: options.method || (options.body !== undefined ? "POST" : "GET"), headers: {} };
    if (options.body instanceof Blob || options.body instanceof ArrayBuffer) {
      init.body = options.body;
      init.headers["Content-Type"] = options.contentType || "application/octet-stream";
    } else if (options.body !== undefined) {
      init.body = JSON.stringify(options.body);
      init.headers["Content-Type"] = "application/json";
    }
    const response = await fetch(path, init);
    const text = await response.text();
    let data = null;
    try { data = text ? JSON.parse(text) : null; } catch (e) { data = { detail: text }; }
    if (!response.ok) {
      const error = new Error((data && data.detail) || response.statusText);
      error.status = response.status;
      throw error;
    }
    return data;
  },

  say(text, isError = false) {
    const box = document.getElementById("message");
    box.textContent = text;
    box.className = isError ? "error" : "";
  },

  // Run fn, showing any error it throws in the header.
  async guard(fn) {
    try { return await fn(); } catch (error) { teach.say(error.message, true); return undefined; }
  },

  // Poll /api/<ws>/job until it ends; onUpdate(job) on each poll. Resolves with the final job.
  async follow(ws, element, onUpdate) {
    for (;;) {
      const job = await teach.api(`/api/${ws}/job`);
      if (element) element.textContent = job.state === "none" ? "" :
        `${job.kind}: ${job.done}/${job.total} ${job.state}${job.error ? " – " + job.error : ""}`;
      if (onUpdate) onUpdate(job);
      if (job.state !== "running") return job;
      await new Promise((resolve) => setTimeout(resolve, 200));
    }
  },

  // A grey or colour map (rows of numbers) drawn on a canvas, scaled to [0, 255].
  drawMap(canvas, rows, scale = 8) {
    const h = rows.length, w = rows[0].length;
    canvas.width = w * scale; canvas.height = h * scale;
    const ctx = canvas.getContext("2d");
    let lo = Infinity, hi = -Infinity;
    for (const row of rows) for (const v of row) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    const span = hi > lo ? hi - lo : 1;
    for (let r = 0; r < h; r++) for (let c = 0; c < w; c++) {
      const g = Math.round(255 * (rows[r][c] - lo) / span);
      ctx.fillStyle = `rgb(${g},${g},${g})`;
      ctx.fillRect(c * scale, r * scale, scale, scale);
    }
  },
};

document.querySelectorAll(".tab").forEach((button) => button.addEventListener("click", () => {
  document.querySelectorAll(".tab").forEach((b) => b.classList.toggle("active", b === button));
  document.querySelectorAll(".workspace").forEach((s) => s.classList.toggle("active", s.id === button.dataset.tab));
  document.dispatchEvent(new CustomEvent("teach:tab", { detail: button.dataset.tab }));
}));

// The workspaces this server mounts: tabs of the others are hidden, and the first one shown is opened.
teach.mounted = teach.api("/api/workspaces").then((data) => {
  const names = data.workspaces;
  const buttons = [...document.querySelectorAll(".tab")];
  for (const button of buttons) button.hidden = !names.includes(button.dataset.tab);
  const active = buttons.find((b) => b.classList.contains("active"));
  if (active && active.hidden) {
    const first = buttons.find((b) => !b.hidden);
    if (first) first.click();
  }
  return names;
}).catch((error) => { teach.say(error.message, true); return []; });
