// The participant page: renders the server's current step and sends the participant's actions.
// The server owns the order of steps; this page only shows what the state endpoint says, and
// every answer carries an idempotency key, so a retried request is stored once. A request that
// fails on the way (no connection, a time-out, a busy or restarting server) is sent again, with
// the same body and key, until the server answers: the page shows "Reconnecting…" meanwhile and
// never drops an answer the participant gave.
const token = document.body.dataset.token;
const api = `/api/participants/${encodeURIComponent(token)}`;
const POLL_MS = 400;
const CLICK_RECHECK_MS = 250; // a click not back with the first read is looked for again
const REQUEST_TIMEOUT_MS = 15000;
const RETRY_FIRST_MS = 500;
const RETRY_MAX_MS = 8000;
const RETRY_STATUSES = new Set([429, 500, 502, 503, 504]);
const ORDINALS = ["1st", "2nd", "3rd", "4th", "5th", "6th", "7th", "8th", "9th", "10th"];

const $ = (id) => document.getElementById(id);
let state = null;
let shownAt = performance.now();
let pollTimer = null;
let renderedKey = null;
let appliedPick = 0; // highest 3D click sequence number already applied
let viewerDrawn = false; // the 3D view drew its scene (it says so: static/viewer/frame.js)
let clickedAt = 0; // when the participant last clicked in the 3D view (ms), 0: answered

function newKey() {
  const bytes = new Uint8Array(12);
  crypto.getRandomValues(bytes);
  return Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}

// One idempotency key per step, kept across reloads of this tab.
function stepKey(index) {
  const name = `idem:${token}:${index}`;
  let key = sessionStorage.getItem(name);
  if (!key) {
    key = newKey();
    sessionStorage.setItem(name, key);
  }
  return key;
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
let reconnecting = 0; // requests waiting to be sent again

function showReconnecting(delta) {
  reconnecting += delta;
  $("connection").hidden = reconnecting === 0;
}

async function send(method, url, body) {
  const abort = new AbortController();
  const timer = setTimeout(() => abort.abort(), REQUEST_TIMEOUT_MS);
  try {
    return await fetch(url, {
      method,
      headers: body ? { "Content-Type": "application/json" } : {},
      body: body ? JSON.stringify(body) : undefined,
      signal: abort.signal,
    });
  } finally {
    clearTimeout(timer);
  }
}

// Sends until the server answers with anything but a retryable failure; then returns the body,
// or throws an Error with the server's message and .status. With retry false (the 3D badges of
// a draft, a convenience only), a failure is thrown at once. A 409 after a retry means an earlier
// attempt got through and the step moved on: .retried tells the caller to re-read the state.
async function call(method, url, body, { retry = true } = {}) {
  let wait = RETRY_FIRST_MS;
  let attempts = 0;
  try {
    for (;;) {
      attempts += 1;
      let response = null;
      try {
        response = await send(method, url, body);
      } catch (err) {
        if (!retry) throw err;
      }
      if (response && !(retry && RETRY_STATUSES.has(response.status))) {
        if (response.status === 204) return {};
        const data = await response.json().catch(() => ({}));
        if (!response.ok) {
          const detail = Array.isArray(data.detail)
            ? data.detail.map((d) => d.msg).join("; ")
            : data.detail || response.statusText;
          const error = new Error(detail);
          error.status = response.status;
          error.retried = attempts > 1;
          error.stored = data.stored || null; // a step answered before: what the server kept
          throw error;
        }
        return data;
      }
      if (attempts === 1) showReconnecting(1);
      const after = Number(response && response.headers.get("Retry-After")) * 1000;
      await sleep(Math.max(after || 0, wait * (0.75 + Math.random() / 2)));
      wait = Math.min(wait * 2, RETRY_MAX_MS);
    }
  } finally {
    if (attempts > 1) showReconnecting(-1);
  }
}

function setStatus(text) { $("status").textContent = text || ""; }

// An error shows beside what it is about: a field (a rank's list, a question's input, the
// submit button), or at the bottom of the panel when it is about no field (an unknown link).
// Setting one clears the others.
function setError(text, field = null) {
  for (const old of document.querySelectorAll(".field-error")) {
    const owner = old.dataset.for && $(old.dataset.for);
    if (owner) owner.removeAttribute("aria-invalid");
    old.remove();
  }
  $("error").textContent = "";
  if (!text) return;
  if (!field) {
    $("error").textContent = text;
    return;
  }
  const message = el("p", {
    className: "field-error", id: `${field.id}-error`, textContent: text,
  });
  message.setAttribute("role", "alert");
  message.dataset.for = field.id;
  field.setAttribute("aria-invalid", "true");
  field.setAttribute("aria-describedby", message.id);
  const row = field.closest(".rank-row, .question") || field;
  row.after(message);
}

function el(tag, props = {}, ...children) {
  const node = document.createElement(tag);
  Object.assign(node, props);
  for (const child of children) node.append(child);
  return node;
}

function paragraphs(text) {
  return text.split(/\n\s*\n/).map((p) => el("p", { textContent: p.trim() }));
}

function swatch(color) {
  const span = el("span", { className: "swatch" });
  span.style.background = color;
  return span;
}

// Where the participant is, in their words: "Practice", "Motion 3 of 30", "Questions".
const STAGES = {
  consent: "Before you start", check: "Before you start", instructions: "Instructions",
  question: "Questions", demographics: "Questions", done: "Finished", declined: "Finished",
};

function progressText(s) {
  if (s.trial) return s.trial.is_practice ? "Practice" : `Motion ${s.trial.number} of ${s.n_trials}`;
  return STAGES[s.step.kind] || "";
}

function renderProgress(s) {
  const { done, total } = s.progress;
  $("progress-text").textContent = progressText(s);
  $("progress-fill").style.width = `${Math.round((100 * done) / Math.max(total, 1))}%`;
}

// A 409 after a retry: an earlier attempt was stored and the step moved on.
function movedOn(err) {
  return err.status === 409 && err.retried;
}

// A 409 that carries the stored answer: this step was answered before (another tab, a reload
// in the middle of a submission), and that answer counts, not the one just sent.
function kept(err) {
  return err.status === 409 && err.stored ? err.stored : null;
}

// Tells the participant, above the step that follows, which answer was kept.
function showKept(text) {
  const note = el("p", { className: "kept", textContent: text });
  note.setAttribute("role", "status");
  $("step").prepend(note);
}

function ordinal(rank) { return ORDINALS[rank - 1] || `${rank}th`; }

function rankingWords(ranking, objects) {
  const labels = new Map(objects.map((obj) => [obj.id, obj.label]));
  return ranking.map((id, i) => `${ordinal(i + 1)} ${labels.get(id) ?? id}`).join(", ");
}

async function answer(value) {
  const s = state;
  setError("");
  let stored = null;
  try {
    await call("POST", `${api}/answers`, {
      step: s.step.index,
      value,
      idempotency_key: stepKey(s.step.index),
      client_response_time_ms: Math.round(performance.now() - shownAt),
    });
  } catch (err) {
    stored = kept(err);
    if (!movedOn(err) && !stored) throw err;
  }
  await refresh();
  if (stored) showKept("You had answered this page before; that answer was kept.");
}

// While an answer is on its way (retries included), no other answer to the step can be given.
function busyButton(button, action) {
  button.addEventListener("click", async () => {
    const buttons = [...$("step").querySelectorAll("button")];
    for (const b of buttons) b.disabled = true;
    try {
      await action();
    } catch (err) {
      setError(err.message, button);
      for (const b of buttons) b.disabled = false;
    }
  });
}

function renderConsent(s) {
  const agree = el("button", { id: "consent-agree", textContent: s.page.agree_label });
  const decline = el("button", {
    id: "consent-decline", className: "secondary", textContent: s.page.decline_label,
  });
  busyButton(agree, () => answer({ agree: true }));
  busyButton(decline, () => answer({ agree: false }));
  $("step").replaceChildren(
    el("h2", { textContent: "Consent" }), ...paragraphs(s.page.text), el("div", { className: "buttons" }, agree, decline),
  );
}

// WebGL renderers that draw on the CPU; the viewer page tells them apart the same way
// (static/viewer/antialias.js) and then draws without multisampling.
const SOFTWARE_GL = /swiftshader|llvmpipe|softpipe|software|basic render/i;

function webglSupport() {
  try {
    const canvas = document.createElement("canvas");
    const gl = canvas.getContext("webgl2") || canvas.getContext("webgl");
    if (!gl) return { webgl: false };
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    const lose = gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();
    return { webgl: true, software_gl: SOFTWARE_GL.test(name) };
  } catch {
    return { webgl: false };
  }
}

function renderCheck(s) {
  const button = el("button", { id: "check-continue", textContent: "Continue" });
  const message = el("p", { id: "check-message" });
  const support = webglSupport();  // once: every probe makes a WebGL context
  const evaluate = () => {
    const webgl = support.webgl;
    const width = window.innerWidth;
    const height = window.innerHeight;
    const problems = [];
    if (!webgl) problems.push("your browser cannot show 3D graphics (WebGL is off or unsupported)");
    if (width < s.page.min_width || height < s.page.min_height) {
      problems.push(`the window is ${width} x ${height} pixels, smaller than ${s.page.min_width} x ${s.page.min_height}: please enlarge it`);
    }
    message.textContent = problems.length
      ? `Before you continue: ${problems.join("; ")}.`
      : "Your browser is ready.";
    button.disabled = problems.length > 0;
    return webgl ? { webgl, width, height, software_gl: support.software_gl } : { webgl, width, height };
  };
  window.addEventListener("resize", evaluate);
  busyButton(button, () => answer(evaluate()));
  $("step").replaceChildren(
    el("h2", { textContent: "Checking your browser" }),
    el("p", { textContent: "The study shows a 3D view of a robot; it needs WebGL and a large window." }),
    message, button,
  );
  evaluate();
}

function renderInstructions(s) {
  const button = el("button", { id: "instructions-continue", textContent: "Start the practice" });
  busyButton(button, () => answer({}));
  $("step").replaceChildren(el("h2", { textContent: "Instructions" }), ...paragraphs(s.page.text), button);
}

function renderPlay(s) {
  const text = s.step.section === 1
    ? (s.trial.is_practice
      ? "This is a practice motion. Press Play when you are ready; the robot moves and then stops."
      : "Watch the robot closely. Press Play when you are ready; the motion plays once and then stops.")
    : (s.page && s.page.from_start
      ? `Press Play to watch the motion again from the start, this time up to the end of section ${s.step.section}.`
      : `Press Play to see section ${s.step.section} of the motion.`);
  const button = el("button", { id: "play", textContent: `Play section ${s.step.section}` });
  busyButton(button, async () => {
    try {
      update(await call("POST", `${api}/play`, { trial: s.step.trial, section: s.step.section }));
    } catch (err) {
      if (!movedOn(err)) throw err;
      await refresh();
    }
  });
  $("step").replaceChildren(el("p", { textContent: text }), button);
}

function objectName(obj) {
  return obj.name && obj.name !== obj.label ? `${obj.label} (${obj.name})` : `Object ${obj.label}`;
}

function currentRanking() {
  return [...document.querySelectorAll("#ranking select")].map((sel) => Number(sel.value) || null);
}

// The badges in 3D are numbered as the lists: an empty rank is sent as null, so the ranks after
// it keep their numbers ([–, H, P] badges H "#2" and P "#3").
function sendDraft() {
  const ranking = currentRanking();
  // Badges are a convenience only: not retried, and a failure is not shown.
  call("POST", `${api}/draft`, { ranking }, { retry: false }).catch(() => {});
}

// A click in the 3D view fills the next empty rank; clicking a ranked object removes it.
function applyPick(objectId) {
  const selects = [...document.querySelectorAll("#ranking select")];
  const ranked = selects.find((sel) => Number(sel.value) === objectId);
  const obj = state && state.trial ? state.trial.objects.find((o) => o.id === objectId) : null;
  const name = obj ? objectName(obj) : `Object ${objectId}`;
  clickedAt = 0;
  if (ranked) {
    ranked.value = "";
    setPickFeedback(`${name}: taken off the ranking.`);
  } else {
    const empty = selects.find((sel) => !sel.value);
    if (!empty) {
      setPickFeedback("");
      return setError("All ranks are filled; click a ranked object to remove it first.", $("submit-ranking"));
    }
    empty.value = String(objectId);
    setPickFeedback(`${name}: ranked ${ORDINALS[selects.indexOf(empty)] || selects.indexOf(empty) + 1}.`);
  }
  setError("");
  sendDraft();
}

// What a click in the 3D view did, said at once beside the ranking (it waits for the server).
function setPickFeedback(text) {
  const line = $("pick-feedback");
  if (line) line.textContent = text;
}

// The 3D view (same origin) tells the page when its scene is drawn and when it is clicked.
window.addEventListener("message", (event) => {
  const frame = $("viewer");
  if (event.origin !== location.origin || !frame || event.source !== frame.contentWindow) return;
  const what = event.data && event.data.studyViewer;
  if (what === "drawn") {
    viewerDrawn = true;
    if (state) update(state);
  } else if (what === "click" && state && state.step.kind === "rank") {
    clickedAt = performance.now();
    setPickFeedback("Finding the object you clicked…");
    refresh(); // at once, not at the next poll
    setTimeout(() => { if (clickedAt) refresh(); }, CLICK_RECHECK_MS);
  }
});

function renderRank(s) {
  const form = el("form", { id: "ranking" });
  form.append(el("p", {
    textContent: `Which object is the robot reaching for? Rank the ${s.ranking_size} most likely, most likely first. Click objects in the 3D view or choose them below.`,
  }));
  const objects = s.trial.objects;
  for (let rank = 0; rank < s.ranking_size; rank++) {
    const select = el("select", { id: `rank-${rank + 1}`, name: `rank-${rank + 1}` });
    select.append(new Option("Choose an object…", ""));
    for (const obj of objects) select.append(new Option(objectName(obj), String(obj.id)));
    select.addEventListener("change", () => {
      // Choosing an object already ranked elsewhere moves it here.
      for (const other of form.querySelectorAll("select")) {
        if (other !== select && other.value === select.value) other.value = "";
      }
      sendDraft();
    });
    form.append(el("div", { className: "rank-row" },
      el("label", { htmlFor: select.id, textContent: `${ORDINALS[rank] || rank + 1} choice` }), select));
  }
  const legend = el("p", { className: "legend" });
  for (const obj of objects) {
    legend.append(el("span", {}, swatch(obj.color), document.createTextNode(objectName(obj))));
  }
  const submit = el("button", { id: "submit-ranking", type: "submit", textContent: "Submit ranking" });
  const feedback = el("p", { id: "pick-feedback", className: "pick-feedback" });
  feedback.setAttribute("aria-live", "polite");
  form.append(feedback, submit, legend);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const ranking = currentRanking();
    const selects = [...form.querySelectorAll("select")];
    const empty = ranking.indexOf(null);
    if (empty >= 0) return setError("Please choose an object for this rank.", selects[empty]);
    const repeated = ranking.findIndex((v, i) => ranking.indexOf(v) !== i);
    if (repeated >= 0) return setError("This object is ranked already.", selects[repeated]);
    submit.disabled = true;
    setError("");
    try {
      await call("POST", `${api}/rankings`, {
        trial: s.step.trial,
        section: s.step.section,
        ranking,
        idempotency_key: stepKey(s.step.index),
        client_response_time_ms: Math.round(performance.now() - shownAt),
      });
    } catch (err) {
      const stored = kept(err);
      if (stored) {
        await refresh();
        showKept(`You had ranked this section before; that ranking was kept: ${rankingWords(stored.ranking, objects)}.`);
        return;
      }
      if (!movedOn(err)) {
        setError(err.message, submit);
        submit.disabled = false;
        return;
      }
    }
    await refresh();
  });
  $("step").replaceChildren(form);
  // Clicks made before this render (another tab, before a reload) are not replayed.
  appliedPick = Math.max(appliedPick, ...s.picks.map((p) => p[0]), 0);
  form.querySelector("select").focus();
}

function questionInput(q) {
  const id = `answer-${q.id}`;
  if (q.kind === "choice") {
    const select = el("select", { id, name: q.id });
    select.append(new Option("Choose…", ""));
    for (const option of q.options) select.append(new Option(option, option));
    if (!q.other_option) return select;
    // The "other" option opens a text field for the participant's own words.
    const wrap = el("span", { className: "other-answer" });
    const text = el("input", { id: `${id}-text`, name: q.text_id, type: "text", maxLength: 200 });
    const label = el("label", { htmlFor: text.id, textContent: `${q.other_option}: in your words (optional)` });
    const other = el("span", { className: "other-text" }, label, text);
    other.hidden = true;
    select.addEventListener("change", () => {
      other.hidden = select.value !== q.other_option;
      if (!other.hidden) text.focus();
    });
    wrap.append(select, other);
    return wrap;
  }
  if (q.kind === "number") {
    const wrap = el("span", { className: "number-answer" });
    const input = el("input", { id, name: q.id, type: "number", inputMode: "numeric" });
    if (q.min !== null) input.min = q.min;
    if (q.max !== null) input.max = q.max;
    wrap.append(input);
    if (q.prefer_not_to_say) {
      const box = el("input", { type: "checkbox", id: `${id}-pnts` });
      box.addEventListener("change", () => { input.disabled = box.checked; });
      wrap.append(box, el("label", { htmlFor: box.id, textContent: "Prefer not to say" }));
    }
    return wrap;
  }
  return el("textarea", { id, name: q.id, rows: 5, maxLength: q.max_length });
}

function readAnswer(q) {
  const input = $(`answer-${q.id}`);
  const pnts = $(`answer-${q.id}-pnts`);
  if (pnts && pnts.checked) return "Prefer not to say";
  if (q.kind === "number") return input.value === "" ? null : Number(input.value);
  return input.value === "" ? null : input.value;
}

function renderQuestions(s) {
  const form = el("form", { id: "questions" });
  if (s.step.kind === "demographics") form.append(el("h2", { textContent: "About you" }));
  for (const q of s.page.questions) {
    form.append(el("div", { className: "question" },
      el("label", { htmlFor: `answer-${q.id}`, textContent: q.prompt }), questionInput(q)));
  }
  const submit = el("button", { id: "submit-answer", type: "submit", textContent: "Continue" });
  form.append(submit);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    submit.disabled = true;
    try {
      const value = Object.fromEntries(s.page.questions.map((q) => [q.id, readAnswer(q)]));
      for (const q of s.page.questions) {
        const text = q.text_id && $(`answer-${q.id}-text`);
        if (text && value[q.id] === q.other_option && text.value.trim()) value[q.text_id] = text.value;
      }
      await answer(value);
    } catch (err) {
      // The server names the question: "<prompt>: <problem>".
      const q = s.page.questions.find((item) => err.message.startsWith(`${item.prompt}: `));
      if (q) setError(err.message.slice(q.prompt.length + 2), $(`answer-${q.id}`));
      else setError(err.message, submit);
      submit.disabled = false;
    }
  });
  $("step").replaceChildren(form);
}

function renderFinished(s) {
  const declined = s.step.kind === "declined";
  const children = [
    el("h2", { textContent: declined ? "Thank you for your time" : "Thank you!" }),
    el("p", {
      textContent: declined
        ? "You chose not to take part; nothing else will be asked. Your code:"
        : "All your answers are saved. Your completion code:",
    }),
    el("p", { id: "completion-code", className: "code", textContent: s.page.code }),
  ];
  if (s.page.redirect_url) {
    children.push(el("p", { textContent: "Taking you back to the study platform…" }));
    // Only after the server confirmed the last answer (this render follows its response).
    setTimeout(() => { window.location.href = s.page.redirect_url; }, 1500);
  } else {
    children.push(el("p", { textContent: "You may close this window." }));
  }
  $("step").replaceChildren(...children);
}

const RENDERERS = {
  consent: renderConsent,
  check: renderCheck,
  instructions: renderInstructions,
  play: renderPlay,
  rank: renderRank,
  question: renderQuestions,
  demographics: renderQuestions,
  done: renderFinished,
  declined: renderFinished,
};

function update(s) {
  state = s;
  document.title = s.title;
  $("title").textContent = s.title;
  document.body.dataset.step = s.step.kind;
  // The 3D view stays loaded (off screen) between trials, so it is ready when a motion starts.
  $("layout").classList.toggle("no-view", !s.trial);
  renderProgress(s);
  const key = `${s.step.kind}:${s.step.index}`;
  if (key !== renderedKey) {
    renderedKey = key;
    shownAt = performance.now();
    setError("");
    RENDERERS[s.step.kind](s);
  }
  if (s.step.kind === "rank") {
    for (const [seq, objectId] of s.picks) {
      if (seq > appliedPick) {
        appliedPick = seq;
        applyPick(objectId);
      }
    }
  }
  const play = $("play");
  if (s.step.kind === "play") {
    const connecting = !viewerDrawn || s.viewers === 0 || s.playback === "waiting_for_viewer";
    if (s.playback === "playing") setStatus("The robot is moving…");
    else if (connecting) setStatus("Connecting the 3D view…");
    else setStatus("");
    if (play) play.disabled = s.viewers === 0 || s.playback !== "idle";
  } else {
    setStatus("");
  }
  schedulePoll();
}

function schedulePoll() {
  clearTimeout(pollTimer);
  if (state && (state.step.kind === "play" || state.step.kind === "rank")) {
    pollTimer = setTimeout(refresh, POLL_MS);
  }
}

async function refresh() {
  try {
    update(await call("GET", api)); // retried until the server answers
  } catch (err) {
    setError(err.message); // e.g. an unknown link
  }
}

refresh();
