"""The pages a participant sees, and the admin view: self-contained HTML with a little JavaScript.

One page walks through the study's stages (consent and instructions, the quiz, the game, the survey,
the completion code), each a section shown in turn; the stage comes from the server (``/api/me``), so
a reload resumes where the participant was.  The board is an SVG drawn from the server's state - the
page never decides a move's outcome - with the agent's simultaneous move shown as a trail from its
previous cell.  Keys: Right = drive on, Down = pull over, Up = back onto the road, Space (or S) =
stay; the same as buttons for touch screens.  The viewBox scales the board to a phone's width.
"""
from __future__ import annotations

import html
import json

from narrow_road.grid.rules import GridConfig
from narrow_road.study.questions import QUIZ, SURVEY

_PAGE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>__TITLE__</title>
<style>
 body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;background:#f4f5f7;color:#1d2330}
 main{max-width:760px;margin:0 auto;padding:16px}
 h1{font-size:1.35rem;margin:.4em 0}
 section{background:#fff;border-radius:10px;padding:16px 18px;margin:12px 0;box-shadow:0 1px 3px #0002}
 .hidden{display:none}
 button{font-size:1.05rem;padding:.55em 1em;border-radius:8px;border:1px solid #99a;background:#fff;cursor:pointer}
 button.primary{background:#2456c9;color:#fff;border-color:#2456c9}
 button:disabled{opacity:.35;cursor:default}
 #controls{display:grid;grid-template-columns:repeat(4,1fr);gap:8px;margin-top:10px}
 #controls button{padding:.8em .2em;font-size:1.1rem}
 #board{width:100%;height:auto;display:block;touch-action:manipulation}
 .status{display:flex;justify-content:space-between;flex-wrap:wrap;gap:8px;font-size:1.05rem;margin:.3em 0}
 .q{margin:12px 0} .q p{margin:.2em 0 .4em;font-weight:600}
 .scale{display:flex;gap:4px;flex-wrap:wrap;align-items:center}
 .scale label{display:flex;flex-direction:column;align-items:center;font-size:.85rem;min-width:2.2em}
 .err{color:#b00020;font-weight:600}
 #outcome{font-size:1.25rem;font-weight:700;margin:.4em 0}
 #code{font-size:2rem;font-weight:800;letter-spacing:.12em;color:#2456c9}
 kbd{border:1px solid #aab;border-radius:4px;padding:0 .3em;background:#f7f7fa}
 #timer{font-variant-numeric:tabular-nums}
</style></head>
<body><main>
<h1>__TITLE__</h1>
<div id="error" class="err hidden"></div>

<section id="stage-consent" class="hidden">
 <p>You are invited to take part in a short research study about how people share a narrow road
 with another vehicle. You will read the rules, answer three short questions, play one game
 (about a minute) and answer a few questions about the other driver. No personal information
 is collected; your participant id, if you have one, is stored only in a scrambled form.
 You can stop at any time by closing this page.</p>
 <label><input type="checkbox" id="consent-box"> I agree to take part.</label>
 <p><button id="consent-btn" class="primary" disabled>Start</button></p>
</section>

<section id="stage-instructions" class="hidden">
 <h2>How to play</h2>
 <p>You drive the <b style="color:#d22">red car</b>. It starts at the left end of a one-lane road and must
 reach the <b>right end</b>. The <b style="color:#2456c9">blue car</b>, driven by the computer, comes the other
 way. The road is too narrow for both: one of you has to pull over into a bay in the lower row and let the
 other pass.</p>
 <ul>
  <li>Both cars move <b>at the same time</b>; you do not see the other car's move before you make yours.</li>
  <li>Each move you can <b>drive on</b> (<kbd>&rarr;</kbd>), <b>stay</b> (<kbd>Space</kbd>), <b>pull over</b>
   (<kbd>&darr;</kbd>, where there is a bay) or go <b>back onto the road</b> (<kbd>&uarr;</kbd>). Buttons do the same.</li>
  <li>Every move costs you <b>1 point</b>. Reaching the right end gives you <b>30 points</b>.</li>
  <li>If the cars end up in the same cell, or drive through each other, they <b>collide</b>: both lose
   <b>100 points</b> and the game ends.</li>
 </ul>
 <p><button id="instructions-btn" class="primary">I have read the instructions</button></p>
</section>

<section id="stage-quiz" class="hidden">
 <h2>Three quick questions</h2>
 <form id="quiz-form"></form>
 <div id="quiz-msg" class="err"></div>
 <p><button id="quiz-btn" class="primary">Check my answers</button></p>
</section>

<section id="stage-game" class="hidden">
 <div class="status"><span>Move <b id="move-no">1</b></span><span>Your score: <b id="score">0</b></span>
  <span id="timer-box" class="hidden">Time left: <b id="timer"></b> s</span></div>
 <svg id="board" role="img" aria-label="the road"></svg>
 <div id="last-move" aria-live="polite">&nbsp;</div>
 <div id="controls">
  <button id="btn-stay" data-action="stay" title="Space">&#9632; Stay</button>
  <button id="btn-right" data-action="right" title="Right arrow">&rarr; Drive</button>
  <button id="btn-down" data-action="down" title="Down arrow">&darr; Pull over</button>
  <button id="btn-up" data-action="up" title="Up arrow">&uarr; Back</button>
 </div>
 <div id="outcome" aria-live="polite"></div>
 <p><button id="to-survey" class="primary hidden">Continue</button></p>
</section>

<section id="stage-survey" class="hidden">
 <h2>About the other driver</h2>
 <p>How much do you agree with each statement? 1 = strongly disagree, 7 = strongly agree.</p>
 <form id="survey-form"></form>
 <div class="q"><p>Do you have a driving licence?</p>
  <select id="drivinglicense"><option value="">(choose)</option><option value="valid">Yes, a valid one</option>
  <option value="invalid">Yes, but it has expired</option><option value="none">No</option></select></div>
 <div id="survey-msg" class="err"></div>
 <p><button id="survey-btn" class="primary">Submit</button></p>
</section>

<section id="stage-done" class="hidden">
 <h2>Thank you!</h2>
 <p>Your completion code:</p><p id="code"></p>
 <p>Copy it back to the page that sent you here.</p>
</section>
</main>
<script>
"use strict";
const CONFIG = __CONFIG__;
const N = CONFIG.n, BAYS = CONFIG.bays ? new Set(CONFIG.bays) : null;
let token = sessionStorage.getItem("nr-token");
let state = null, busy = false, timerId = null, deadline = null;
const $ = (id) => document.getElementById(id);

function showError(msg) { const e = $("error"); e.textContent = msg || ""; e.classList.toggle("hidden", !msg); }
async function api(method, path, body) {
  const opt = {method, headers: {"Content-Type": "application/json"}};
  if (token) opt.headers["X-Study-Token"] = token;
  if (body !== undefined) opt.body = JSON.stringify(body);
  const r = await fetch(path, opt);
  const data = await r.json().catch(() => ({error: "bad response " + r.status}));
  if (!r.ok) throw new Error(data.error || ("error " + r.status));
  return data;
}
function show(stage) {
  for (const s of ["consent", "instructions", "quiz", "game", "survey", "done"])
    $("stage-" + s).classList.toggle("hidden", s !== stage);
  document.body.dataset.stage = stage;
}
async function goto(stage, me) {
  showError("");
  if (stage === "quiz") buildQuiz();
  if (stage === "game") { show("game"); render(await api("POST", "/api/me/game")); return; }
  if (stage === "survey") buildSurvey();
  if (stage === "done" && me && me.code) $("code").textContent = me.code;
  show(stage);
  if (stage === "quiz") {            // the rules stay readable above the quiz
    $("stage-instructions").classList.remove("hidden"); $("instructions-btn").classList.add("hidden");
  }
}

// ---- consent, instructions, quiz -------------------------------------------------------------
$("consent-box").addEventListener("change", (e) => { $("consent-btn").disabled = !e.target.checked; });
$("consent-btn").addEventListener("click", async () => {
  const q = new URLSearchParams(location.search);
  const pid = q.get("pid") || q.get("PROLIFIC_PID") || q.get("workerId") || null;
  try {
    const r = await api("POST", "/api/participants", {pid, consent: true});
    token = r.token; sessionStorage.setItem("nr-token", token);
    const me = await api("GET", "/api/me"); await goto(me.stage, me);
  } catch (e) { showError(e.message); }
});
$("instructions-btn").addEventListener("click", async () => {
  try { const r = await api("POST", "/api/me/instructions"); await goto(r.stage); } catch (e) { showError(e.message); }
});
function buildQuiz() {
  const f = $("quiz-form"); if (f.childElementCount) return;
  for (const q of CONFIG.quiz_questions) {
    const d = document.createElement("div"); d.className = "q";
    d.innerHTML = "<p></p>"; d.firstChild.textContent = q.text;
    for (const o of q.options) {
      const l = document.createElement("label"); l.style.display = "block";
      l.innerHTML = `<input type="radio" name="quiz-${q.key}" value="${o.key}" id="quiz-${q.key}-${o.key}"> `;
      l.appendChild(document.createTextNode(o.text)); d.appendChild(l);
    }
    f.appendChild(d);
  }
}
$("quiz-btn").addEventListener("click", async () => {
  const answers = {};
  for (const q of CONFIG.quiz_questions) {
    const c = document.querySelector(`input[name="quiz-${q.key}"]:checked`);
    if (c) answers[q.key] = c.value;
  }
  try {
    const r = await api("POST", "/api/me/quiz", {answers});
    if (r.passed) await goto("game");
    else $("quiz-msg").textContent = `${r.wrong.length} answer(s) are not right. Please read the rules again and retry.`;
  } catch (e) { showError(e.message); }
});

// ---- the board -------------------------------------------------------------------------------
const CW = 100, CH = 80, PAD = 10;
function cellXY(name) {
  if (!name || name === "a-9") return null;
  const row = name[0] === "a" ? 0 : 1, col = parseInt(name.slice(1), 10) - 1;
  return [PAD + col * CW + CW / 2, PAD + row * CH + CH / 2];
}
function car(x, y, colour, dir, label) {
  const w = 70, h = 44;
  return `<g transform="translate(${x},${y})"><rect x="${-w/2}" y="${-h/2}" width="${w}" height="${h}" rx="10" fill="${colour}" stroke="#111" stroke-width="2"/>` +
    `<path d="M ${dir*18} 0 L ${-dir*6} -12 L ${-dir*6} 12 Z" fill="#fff"/>` +
    `<text x="0" y="${h/2 + 16}" font-size="15" text-anchor="middle" fill="#111">${label}</text></g>`;
}
function trail(from, to, colour) {
  const a = cellXY(from), b = cellXY(to);
  if (!a || !b) return "";
  if (a[0] === b[0] && a[1] === b[1]) return `<circle cx="${a[0]}" cy="${a[1]}" r="40" fill="none" stroke="${colour}" stroke-width="3" stroke-dasharray="6 5"/>`;
  return `<rect x="${a[0]-35}" y="${a[1]-22}" width="70" height="44" rx="10" fill="none" stroke="${colour}" stroke-width="3" stroke-dasharray="6 5"/>` +
    `<line x1="${a[0]}" y1="${a[1]}" x2="${b[0]}" y2="${b[1]}" stroke="${colour}" stroke-width="4" stroke-dasharray="8 6" marker-end="url(#arrow-${colour.slice(1)})"/>`;
}
function render(s) {
  state = s;
  const W = 2 * PAD + N * CW, H = 2 * PAD + 2 * CH + 22;
  let g = `<defs>` + ["d22", "2456c9"].map(c => `<marker id="arrow-${c}" viewBox="0 0 10 10" refX="6" refY="5" markerWidth="5" markerHeight="5" orient="auto"><path d="M0 0 L10 5 L0 10 z" fill="#${c}"/></marker>`).join("") + `</defs>`;
  g += `<rect x="0" y="0" width="${W}" height="${H}" fill="#7cb36a"/>`;
  for (let c = 0; c < N; c++) {
    g += `<rect x="${PAD + c*CW}" y="${PAD}" width="${CW}" height="${CH}" fill="#555" stroke="#eee" stroke-width="2"/>`;
    g += `<text x="${PAD + c*CW + 6}" y="${PAD + 16}" font-size="13" fill="#ddd">a${c+1}</text>`;
    if (!BAYS || BAYS.has(c + 1)) {
      g += `<rect x="${PAD + c*CW}" y="${PAD + CH}" width="${CW}" height="${CH}" fill="#8a8a8a" stroke="#eee" stroke-width="2"/>`;
      g += `<text x="${PAD + c*CW + 6}" y="${PAD + CH + 16}" font-size="13" fill="#eee">b${c+1}</text>`;
    }
  }
  g += `<text x="${PAD + (N-1)*CW + CW/2}" y="${H - 4}" font-size="15" text-anchor="middle" fill="#fff" font-weight="700">your goal &#9873;</text>`;
  g += `<text x="${PAD + CW/2}" y="${H - 4}" font-size="15" text-anchor="middle" fill="#fff">blue's goal</text>`;
  if (s.last) { g += trail(s.last.agent.from, s.agent, "#2456c9"); g += trail(s.last.you.from, s.you, "#d22"); }
  const pa = cellXY(s.agent), py = cellXY(s.you);
  g += car(pa[0], pa[1], "#2456c9", -1, "blue");
  g += car(py[0], py[1], "#d22", 1, "you");
  const svg = $("board");
  svg.setAttribute("viewBox", `0 0 ${W} ${H}`); svg.innerHTML = g;
  svg.dataset.you = s.you; svg.dataset.agent = s.agent; svg.dataset.t = s.t;
  $("move-no").textContent = s.t + 1; $("score").textContent = s.score;
  const say = {right: "drove on", left: "drove on", stay: "stayed", down: "pulled over", up: "went back onto the road"};
  $("last-move").textContent = s.last ? `Last move: you ${say[s.last.you.action]}${s.last.timed_out ? " (time ran out)" : ""}, blue ${say[s.last.agent.action]}.` : "Make your first move.";
  for (const b of document.querySelectorAll("#controls button")) b.disabled = s.over || !s.legal.includes(b.dataset.action);
  if (s.over) {
    stopTimer();
    const txt = {arrived: "You reached the end of the road!", collision: "The cars collided.", timeout: "The game reached its move limit."};
    $("outcome").textContent = `${txt[s.outcome] || s.outcome} Your score: ${s.score}.`;
    $("outcome").dataset.outcome = s.outcome;
    $("to-survey").classList.remove("hidden");
  } else startTimer(s);
}
async function move(action, timedOut) {
  if (busy || !state || state.over) return;
  if (!timedOut && !state.legal.includes(action)) return;
  busy = true;
  try { render(await api("POST", `/api/games/${state.game}/moves`, {t: state.t, action, timed_out: !!timedOut})); }
  catch (e) {
    showError(e.message);
    try { render(await api("GET", `/api/games/${state.game}`)); } catch (_) { /* keep the board */ }
  } finally { busy = false; }
}
function stopTimer() { if (timerId) clearInterval(timerId); timerId = null; $("timer-box").classList.add("hidden"); }
function startTimer(s) {
  stopTimer();
  if (!s.move_seconds) return;
  deadline = Date.now() + 1000 * s.move_seconds;
  $("timer-box").classList.remove("hidden");
  const tick = () => {
    const left = Math.max(0, (deadline - Date.now()) / 1000);
    $("timer").textContent = left.toFixed(0);
    if (left <= 0) { stopTimer(); move("stay", true); }
  };
  tick(); timerId = setInterval(tick, 250);
}
const KEYS = {ArrowRight: "right", ArrowDown: "down", ArrowUp: "up", " ": "stay", s: "stay", S: "stay"};
document.addEventListener("keydown", (e) => {
  if (document.body.dataset.stage !== "game" || !(e.key in KEYS)) return;
  e.preventDefault(); move(KEYS[e.key]);
});
for (const b of document.querySelectorAll("#controls button")) b.addEventListener("click", () => move(b.dataset.action));
$("to-survey").addEventListener("click", () => goto("survey"));

// ---- survey ----------------------------------------------------------------------------------
function buildSurvey() {
  const f = $("survey-form"); if (f.childElementCount) return;
  for (const q of CONFIG.survey) {
    const d = document.createElement("div"); d.className = "q";
    d.innerHTML = "<p></p><div class='scale'></div>"; d.firstChild.textContent = q.text;
    for (let v = 1; v <= 7; v++)
      d.lastChild.insertAdjacentHTML("beforeend", `<label><input type="radio" name="survey-${q.key}" value="${v}" id="survey-${q.key}-${v}">${v}</label>`);
    f.appendChild(d);
  }
}
$("survey-btn").addEventListener("click", async () => {
  const body = {}; let missing = 0;
  for (const q of CONFIG.survey) {
    const c = document.querySelector(`input[name="survey-${q.key}"]:checked`);
    if (c) body[q.key] = parseInt(c.value, 10); else missing++;
  }
  if (missing) { $("survey-msg").textContent = "Please answer every statement."; return; }
  body.drivinglicense = $("drivinglicense").value || null;
  try { const r = await api("POST", "/api/me/survey", body); $("code").textContent = r.code; show("done"); }
  catch (e) { showError(e.message); }
});

// ---- start: resume a session or ask for consent -----------------------------------------------
(async () => {
  if (!token) { show("consent"); return; }
  try { const me = await api("GET", "/api/me"); await goto(me.stage, me); }
  catch (e) { sessionStorage.removeItem("nr-token"); token = null; show("consent"); }
})();
</script></body></html>
"""

_ADMIN = r"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>Study admin</title>
<style>body{font-family:system-ui,sans-serif;margin:20px}table{border-collapse:collapse}
td,th{border:1px solid #ccc;padding:4px 10px;text-align:right}th{background:#eef}td:first-child{text-align:left}</style>
</head><body><h1>__TITLE__: admin</h1>
<p>__TOTALS__</p>
<table><tr><th>agent</th><th>participants</th><th>games started</th><th>finished</th><th>partial</th>
<th>completed</th><th>completion rate</th><th>mean agent score</th><th>mean human score</th><th>collisions</th></tr>
__ROWS__</table></body></html>
"""


def participant_page(config, cfg: GridConfig) -> str:
    conf = {"n": cfg.n, "bays": list(cfg.bays) if cfg.bays else None, "move_seconds": config.move_seconds,
            "survey": [{"key": k, "text": t} for k, t in SURVEY],
            "quiz_questions": [{"key": k, "text": t, "options": [{"key": o, "text": ot} for o, ot in opts]}
                               for k, t, opts in QUIZ] if config.quiz else []}
    return (_PAGE.replace("__TITLE__", html.escape(config.title))
            .replace("__CONFIG__", json.dumps(conf).replace("</", "<\\/")))


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.2f}"
    return html.escape(str(v))


def admin_page(config, summary: dict) -> str:
    keys = ("agent", "participants", "games_started", "games_finished", "partial", "completed", "completion_rate",
            "mean_agent_score", "mean_human_score", "collisions")
    rows = "\n".join("<tr>" + "".join(f"<td>{_fmt(r[k])}</td>" for k in keys) + "</tr>" for r in summary["agents"])
    totals = (f"{summary['participants']} participants, {summary['completed']} completed, "
              f"{summary['moves']} moves stored")
    return (_ADMIN.replace("__TITLE__", html.escape(config.title)).replace("__TOTALS__", totals)
            .replace("__ROWS__", rows))
