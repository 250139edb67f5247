// The participant page: shows the server's current step and sends the participant's actions.
// The server owns the order of steps; this page only renders what the state endpoint says.
const token = document.body.dataset.token;
const api = `/api/participants/${encodeURIComponent(token)}`;
const POLL_MS = 400;
const ORDINALS = ["1st", "2nd", "3rd", "4th", "5th", "6th", "7th", "8th", "9th", "10th"];

const $ = (id) => document.getElementById(id);
let state = null;
let rankShownAt = null;
let pollTimer = null;
let renderedKey = null;

async function call(method, url, body) {
  const response = await fetch(url, {
    method,
    headers: body ? { "Content-Type": "application/json" } : {},
    body: body ? JSON.stringify(body) : undefined,
  });
  const data = await response.json().catch(() => ({}));
  if (!response.ok) {
    const detail = Array.isArray(data.detail)
      ? data.detail.map((d) => d.msg).join("; ")
      : data.detail || response.statusText;
    throw new Error(detail);
  }
  return data;
}

function setStatus(text) { $("status").textContent = text; }
function setError(text) { $("error").textContent = text || ""; }

function renderProgress(s) {
  const { done, total } = s.progress;
  const trial = s.step.trial === null ? s.n_trials : s.step.trial + 1;
  $("progress").firstChild.textContent =
    s.step.kind === "done" ? "Finished" : `Motion ${trial} of ${s.n_trials} · section ${s.step.section} of ${s.n_sections}`;
  $("progress-fill").style.width = `${Math.round((100 * done) / Math.max(total, 1))}%`;
}

function swatch(color) {
  const span = document.createElement("span");
  span.className = "swatch";
  span.style.background = color;
  return span;
}

function renderPlay(s) {
  const box = $("step");
  box.replaceChildren();
  const p = document.createElement("p");
  p.textContent = s.step.section === 1
    ? "Watch the robot closely. Press Play when you are ready; the motion plays once and then stops."
    : `Press Play to see section ${s.step.section} of the motion.`;
  const button = document.createElement("button");
  button.id = "play";
  button.textContent = `Play section ${s.step.section}`;
  button.addEventListener("click", async () => {
    button.disabled = true;
    setError("");
    try {
      update(await call("POST", `${api}/play`, { trial: s.step.trial, section: s.step.section }));
    } catch (err) {
      setError(err.message);
      button.disabled = false;
    }
  });
  box.append(p, button);
}

function renderRank(s) {
  const box = $("step");
  box.replaceChildren();
  const form = document.createElement("form");
  form.id = "ranking";
  const intro = document.createElement("p");
  intro.textContent = "Which object is the robot reaching for? Rank every object, most likely first.";
  form.append(intro);
  const objects = s.trial.objects;
  for (let rank = 0; rank < s.ranking_size; rank++) {
    const row = document.createElement("div");
    row.className = "rank-row";
    const label = document.createElement("label");
    label.htmlFor = `rank-${rank + 1}`;
    label.textContent = `${ORDINALS[rank] || rank + 1} choice`;
    const select = document.createElement("select");
    select.id = `rank-${rank + 1}`;
    select.name = `rank-${rank + 1}`;
    select.required = true;
    select.append(new Option("Choose an object…", ""));
    for (const obj of objects) select.append(new Option(`Object ${obj.label}`, String(obj.id)));
    row.append(label, select);
    form.append(row);
  }
  const legend = document.createElement("p");
  legend.className = "status";
  for (const obj of objects) {
    const item = document.createElement("span");
    item.style.marginRight = "0.8rem";
    item.append(swatch(obj.color), document.createTextNode(obj.label));
    legend.append(item);
  }
  const submit = document.createElement("button");
  submit.type = "submit";
  submit.textContent = "Submit ranking";
  form.append(legend, submit);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const ranking = [...form.querySelectorAll("select")].map((el) => Number(el.value));
    if (ranking.some((v) => !v)) return setError("Please choose an object for every rank.");
    if (new Set(ranking).size !== ranking.length) return setError("Each object can be chosen only once.");
    submit.disabled = true;
    setError("");
    try {
      await call("POST", `${api}/rankings`, {
        trial: s.step.trial,
        section: s.step.section,
        ranking,
        client_response_time_ms: Math.round(performance.now() - rankShownAt),
      });
      await refresh();
    } catch (err) {
      setError(err.message);
      submit.disabled = false;
    }
  });
  box.append(form);
  rankShownAt = performance.now();
  form.querySelector("select").focus();
}

function renderDone() {
  const box = $("step");
  box.replaceChildren();
  const h = document.createElement("h2");
  h.textContent = "Thank you!";
  const p = document.createElement("p");
  p.textContent = "Your answers are saved. You may close this window.";
  box.append(h, p);
}

function update(s) {
  state = s;
  renderProgress(s);
  const key = `${s.step.kind}:${s.step.trial}:${s.step.section}`;
  if (key !== renderedKey) {
    renderedKey = key;
    if (s.step.kind === "play") renderPlay(s);
    else if (s.step.kind === "rank") renderRank(s);
    else renderDone();
  }
  const play = $("play");
  if (s.step.kind === "play") {
    if (s.playback === "playing") setStatus("The robot is moving…");
    else if (s.playback === "waiting_for_viewer" || s.viewers === 0) setStatus("Connecting the 3D view…");
    else setStatus("");
    if (play) play.disabled = s.viewers === 0 || s.playback !== "idle";
  } else {
    setStatus("");
  }
  schedulePoll();
}

function schedulePoll() {
  clearTimeout(pollTimer);
  const busy = state && state.step.kind === "play";
  if (busy) pollTimer = setTimeout(refresh, POLL_MS);
}

async function refresh() {
  try {
    update(await call("GET", api));
  } catch (err) {
    setError(`Connection problem: ${err.message}. Retrying…`);
    pollTimer = setTimeout(refresh, 2000);
  }
}

refresh();
