// impactsim live view: the job list and one job drawn as it runs, from the
// server's JSON API and its Server-Sent-Event stream (/api/events). No
// library, no build step: plain DOM and Canvas.
'use strict';

const COLORS = ['#2b7bd6', '#d6482b', '#16803c', '#8a4bd6', '#c08a00', '#00838f', '#6d4c41'];
const MAX_POINTS = 4000;  // live samples kept per series (older ones are thinned)

const live = {
  jobs: new Map(),          // job_id -> {job_id, name, state, progress, sweep_id, seq}
  selected: null,           // job id
  follow: true,             // select the newest running job by itself
  view: null,               // /api/jobs/ID/view of the selected job
  series: null,             // {t, h, kappa, tau[], terms, x[], xd[]} of the selected job
  theta: null,              // its latest joint angles
  summary: null,            // the selected job's summary, once finished
  compare: [],              // [{job, summary, t, h}]
  events: { hello: 0, status: 0, state: 0, dropped: 0 },
  // States of the selected job received (and while it ran), their indices,
  // and how many the server says it published for it.
  states: { job: null, count: 0, whileRunning: 0, published: 0, indices: [] },
  connected: false,
  errors: [],
  source: null,
  dirty: true,
};
window.impactsim = live;

// What a test reads of the page (it is the page's own state).
live.testState = () => ({
  connected: live.connected,
  jobs: [...live.jobs.values()].map(j => ({ job_id: j.job_id, state: j.state, progress: j.progress })),
  selected: live.selected,
  events: live.events,
  states: live.states,
  summary: live.summary,
  summaryText: [...document.querySelectorAll('#summary tr')].map(tr => [...tr.cells].map(c => c.textContent)),
  compare: live.compare.map(c => ({ job: c.job, summary: c.summary, points: c.t.length })),
  compareText: [...document.querySelectorAll('#compare tbody tr')].map(tr => [...tr.cells].map(c => c.textContent)),
  jobRows: document.querySelectorAll('#jobs tbody tr').length,
  errors: live.errors,
});

window.addEventListener('error', e => live.errors.push(String(e.message)));
window.addEventListener('unhandledrejection', e => live.errors.push(String(e.reason)));

const $ = id => document.getElementById(id);
const isFinished = s => s === 'succeeded' || s === 'failed' || s === 'cancelled';

async function getJson(url) {
  const res = await fetch(url, { credentials: 'same-origin', cache: 'no-store' });
  const body = await res.json().catch(() => ({ error: res.statusText }));
  if (!res.ok) throw new Error(url + ': ' + (body.error || res.status));
  return body;
}

function showError(e) { $('error').textContent = e ? String(e.message || e) : ''; }

// ---- the job list -------------------------------------------------------

// The list as the server has it, merged with what the stream said since the
// request left: a job's state only moves forward (queued, running, then
// an end), so a state the stream delivered first is never overwritten by
// the older one in the reply, and a job announced after it stays.
const stateRank = st => (st === 'queued' ? 0 : st === 'running' ? 1 : 2);
async function loadJobs() {
  const page = await getJson('/api/jobs?limit=200');
  const old = live.jobs, fresh = new Map();
  (page.jobs || []).forEach((j, i) => {
    const had = old.get(j.job_id);
    const ahead = had && stateRank(had.state) > stateRank(j.state);
    fresh.set(j.job_id, {
      job_id: j.job_id, name: j.scenario_name || '', sweep_id: j.sweep_id || '', seq: -i,
      state: ahead ? had.state : j.state, progress: ahead ? had.progress : (j.progress || 0) });
  });
  for (const [id, j] of old) if (!fresh.has(id) && j.seq > 0) fresh.set(id, j);
  live.jobs = fresh;
  renderJobs();
}

function renderJobs() {
  const sweeps = new Set([...live.jobs.values()].map(j => j.sweep_id).filter(Boolean));
  const filter = $('sweep-filter');
  for (const s of sweeps) {
    if (![...filter.options].some(o => o.value === s)) filter.add(new Option('sweep ' + s, s));
  }
  const want = filter.value;
  const rows = [...live.jobs.values()].filter(j => !want || j.sweep_id === want)
                                      .sort((a, b) => b.seq - a.seq);
  const body = $('jobs').tBodies[0];
  const checked = new Set([...body.querySelectorAll('input:checked')].map(i => i.value));
  body.replaceChildren(...rows.map(j => {
    const tr = document.createElement('tr');
    tr.dataset.job = j.job_id;
    if (j.job_id === live.selected) tr.className = 'selected';
    const box = document.createElement('input');
    box.type = 'checkbox'; box.value = j.job_id; box.checked = checked.has(j.job_id);
    box.disabled = j.state !== 'succeeded' && j.state !== 'failed';
    box.addEventListener('click', e => e.stopPropagation());
    const cells = [box, j.job_id, j.name, j.state, null];
    cells.forEach((c, i) => {
      const td = document.createElement('td');
      if (c instanceof Node) td.append(c);
      else if (i === 4) {
        const bar = document.createElement('span'); bar.className = 'bar';
        const fill = document.createElement('span'); fill.style.width = Math.round(100 * j.progress) + '%';
        bar.append(fill); td.append(bar, ' ' + Math.round(100 * j.progress) + '%');
      } else td.textContent = c;
      if (i === 3) td.className = 'state-' + j.state;
      tr.append(td);
    });
    tr.addEventListener('click', () => { live.follow = false; select(j.job_id); });
    return tr;
  }));
}

// ---- the event stream ---------------------------------------------------

function connect() {
  if (live.source) live.source.close();
  const url = '/api/events' + (live.selected ? '?job=' + encodeURIComponent(live.selected) : '');
  const source = new EventSource(url);
  live.source = source;
  source.addEventListener('hello', () => {
    live.events.hello++; live.connected = true;
    $('connection').textContent = 'live' + (live.selected ? ' · following ' + live.selected : '');
    // From here on every change arrives on the stream; what changed while
    // there was none (a reconnect, a switch of job) is read again.
    loadJobs().catch(showError);
    const id = live.selected;
    if (id) getJson('/api/jobs/' + encodeURIComponent(id)).then(job => {
      if (id !== live.selected) return;
      $('job-state').textContent = job.state; $('job-state').className = 'state-' + job.state;
      if (isFinished(job.state) && !live.summary) return loadResult(id);
    }).catch(showError);
  });
  source.addEventListener('status', e => onStatus(JSON.parse(e.data)));
  source.addEventListener('state', e => onState(JSON.parse(e.data)));
  source.addEventListener('dropped', e => {
    live.events.dropped += JSON.parse(e.data).count;
    loadJobs().catch(showError);  // what the page shows may be behind: read it again
  });
  source.onerror = () => { live.connected = false; $('connection').textContent = 'reconnecting…'; };
}

let nextSeq = 1;
function onStatus(s) {
  live.events.status++;
  let j = live.jobs.get(s.job);
  if (!j) {
    j = { job_id: s.job, name: '', state: s.state, progress: 0, sweep_id: '', seq: nextSeq++ };
    live.jobs.set(s.job, j);
    getJson('/api/jobs/' + encodeURIComponent(s.job)).then(full => {
      j.name = full.scenario_name || ''; j.sweep_id = full.sweep_id || ''; renderJobs();
    }).catch(() => {});
  }
  if (s.state) j.state = s.state;
  j.progress = s.progress;
  if (s.job === live.selected) {
    live.states.published = s.states_published;
    $('job-state').textContent = j.state + (s.error ? ' — ' + s.error : '');
    $('job-state').className = 'state-' + j.state;
    if (s.finished) loadResult(s.job).catch(showError);
  } else if (live.follow && s.state === 'running' && (!live.selected || isFinished(stateOf(live.selected)))) {
    select(s.job);
  }
  renderJobs();
}

function stateOf(id) { const j = live.jobs.get(id); return j ? j.state : ''; }

function onState(s) {
  live.events.state++;
  if (s.job !== live.selected || !live.series) return;
  const st = live.states;
  st.count++;
  if (!isFinished(stateOf(s.job))) st.whileRunning++;
  if (st.indices.length < 100000) st.indices.push(s.index);
  const v = live.series;
  v.t.push(s.t); v.h.push(s.h); v.kappa.push(s.kappa); v.terms.push(s.terms);
  s.tau.forEach((x, i) => (v.tau[i] = v.tau[i] || []).push(x));
  v.x.push(s.x); v.xd.push(s.x_desired);
  if (v.t.length > MAX_POINTS) thin(v);
  live.theta = s.theta;
  live.dirty = true;
}

// Every other point of a long live series.
function thin(v) {
  const keep = a => a.filter((_, i) => i % 2 === 0);
  v.t = keep(v.t); v.h = keep(v.h); v.kappa = keep(v.kappa); v.terms = keep(v.terms);
  v.tau = v.tau.map(keep); v.x = keep(v.x); v.xd = keep(v.xd);
}

// ---- one job ------------------------------------------------------------

function emptySeries() { return { t: [], h: [], kappa: [], tau: [], terms: [], x: [], xd: [] }; }

async function select(id) {
  live.selected = id;
  live.summary = null;
  live.series = emptySeries();
  live.theta = null;
  live.states = { job: id, count: 0, whileRunning: 0, published: 0, indices: [] };
  $('job-title').textContent = id; $('job-title').className = '';
  $('summary').tBodies[0].replaceChildren();
  connect();
  renderJobs();
  try {
    live.view = await getJson('/api/jobs/' + encodeURIComponent(id) + '/view');
    live.theta = live.theta || live.view.theta0;
    $('job-title').textContent = id + (live.view.name ? ' · ' + live.view.name : '');
    const job = await getJson('/api/jobs/' + encodeURIComponent(id));
    $('job-state').textContent = job.state; $('job-state').className = 'state-' + job.state;
    if (isFinished(job.state)) await loadResult(id);
  } catch (e) { showError(e); }
  live.dirty = true;
}

async function loadResult(id) {
  const r = await getJson('/api/jobs/' + encodeURIComponent(id) + '/result?points=2000');
  if (id !== live.selected) return;
  live.summary = r.summary || {};
  const c = r.columns || {};
  const n = (c.t || []).length, dof = c.dof || 0;
  const v = emptySeries();
  for (let i = 0; i < n; i++) {
    v.t.push(c.t[i]); v.h.push(c.h[i]); v.kappa.push(c.kappa[i]); v.terms.push((c.terms_added || [])[i] || 0);
    for (let j = 0; j < dof; j++) (v.tau[j] = v.tau[j] || []).push(c.tau[i * dof + j]);
    v.x.push([c.x[2 * i], c.x[2 * i + 1]]); v.xd.push([c.x_desired[2 * i], c.x_desired[2 * i + 1]]);
  }
  if (n > 0) { live.series = v; live.theta = c.theta.slice((n - 1) * dof, n * dof); }
  renderSummary(live.summary);
  live.dirty = true;
}

// The summary as rows of (field, value), values as the JSON has them.
function summaryRows(summary) {
  const rows = [];
  const walk = (prefix, v) => {
    if (v === null || v === undefined) return;
    if (Array.isArray(v)) {
      if (v.length && typeof v[0] === 'object') v.forEach((x, i) => walk(prefix + '[' + i + ']', x));
      else rows.push([prefix, v.join(', ')]);
    } else if (typeof v === 'object') Object.keys(v).forEach(k => walk(prefix ? prefix + '.' + k : k, v[k]));
    else rows.push([prefix, String(v)]);
  };
  walk('', summary);
  return rows;
}

function renderSummary(summary) {
  $('summary').tBodies[0].replaceChildren(...summaryRows(summary).map(([k, v]) => {
    const tr = document.createElement('tr');
    const a = document.createElement('td'); a.textContent = k;
    const b = document.createElement('td'); b.textContent = v; b.className = 'num';
    tr.append(a, b);
    return tr;
  }));
}

// ---- drawing ------------------------------------------------------------

function draw() {
  if (live.dirty) {
    live.dirty = false;
    drawArm();
    const v = live.series || emptySeries();
    const view = live.view || {};
    drawChart($('chart-h'), 'H(θ) = nᵀJM⁻¹Jᵀn', v.t, [{ y: v.h }]);
    drawChart($('chart-kappa'), 'κ', v.t, [{ y: v.kappa }]);
    const limits = (view.tau_limit || []).flatMap((l, i) => [{ y: l, color: COLORS[i % COLORS.length] }, { y: -l, color: COLORS[i % COLORS.length] }]);
    drawChart($('chart-tau'), 'τ (N·m) against ±τL', v.t, v.tau.map(y => ({ y })), limits, true);
    drawTerms($('chart-terms'), v.t, v.terms, view.term_names || []);
  }
  requestAnimationFrame(draw);
}

function drawArm() {
  const cv = $('arm'), g = cv.getContext('2d'), view = live.view;
  g.clearRect(0, 0, cv.width, cv.height);
  if (!view) return;
  const reach = view.links.reduce((a, b) => a + b, 0) * 1.1;
  const scale = Math.min(cv.width / (2 * reach), cv.height / (1.6 * reach));
  const ox = cv.width / 2, oy = cv.height * 0.8;
  const px = p => [ox + p[0] * scale, oy - p[1] * scale];
  const line = (pts, color, width, dash) => {
    if (pts.length < 2) return;
    g.beginPath(); g.strokeStyle = color; g.lineWidth = width; g.setLineDash(dash || []);
    pts.forEach((p, i) => { const [x, y] = px(p); i ? g.lineTo(x, y) : g.moveTo(x, y); });
    g.stroke(); g.setLineDash([]);
  };
  for (const w of view.walls) {  // the wall line, hatched on its solid side
    const t = [-w.normal[1], w.normal[0]];
    const a = [w.point[0] - 3 * reach * t[0], w.point[1] - 3 * reach * t[1]];
    const b = [w.point[0] + 3 * reach * t[0], w.point[1] + 3 * reach * t[1]];
    line([a, b], '#555', 3);
    for (let s = -30; s <= 30; s++) {
      const p = [w.point[0] + s * reach / 10 * t[0], w.point[1] + s * reach / 10 * t[1]];
      line([p, [p[0] - 0.05 * reach * (w.normal[0] - t[0]), p[1] - 0.05 * reach * (w.normal[1] - t[1])]], '#999', 1);
    }
  }
  line(view.plan, '#aaa', 1.5, [6, 4]);
  const v = live.series;
  if (v) line(v.x, '#d6482b', 2);
  const theta = live.theta || view.theta0;
  const joints = [[0, 0]];
  let angle = 0;
  view.links.forEach((l, i) => {
    angle += theta[i] || 0;
    const p = joints[i];
    joints.push([p[0] + l * Math.cos(angle), p[1] + l * Math.sin(angle)]);
  });
  line(joints, '#1f3b57', 6);
  g.fillStyle = '#1f3b57';
  joints.forEach(p => { const [x, y] = px(p); g.beginPath(); g.arc(x, y, 5, 0, 2 * Math.PI); g.fill(); });
  g.fillStyle = '#222'; g.font = '12px system-ui';
  const t = v && v.t.length ? v.t[v.t.length - 1] : 0;
  g.fillText('t = ' + t.toFixed(3) + ' s   dashed: planned path   red: tip path', 10, 16);
}

function drawChart(cv, title, t, series, hlines = [], colored = false) {
  const g = cv.getContext('2d');
  g.clearRect(0, 0, cv.width, cv.height);
  const pad = { l: 48, r: 8, t: 18, b: 18 };
  const w = cv.width - pad.l - pad.r, h = cv.height - pad.t - pad.b;
  g.fillStyle = '#222'; g.font = '12px system-ui'; g.fillText(title, pad.l, 12);
  if (!t.length) return;
  const t0 = t[0], t1 = Math.max(t[t.length - 1], t0 + 1e-9);
  let lo = Infinity, hi = -Infinity;
  for (const s of series) for (const y of s.y) if (Number.isFinite(y)) { lo = Math.min(lo, y); hi = Math.max(hi, y); }
  // ±τL are drawn only when the data come near them (a plot of 5 N·m against ±1000 shows nothing).
  const shown = hlines.filter(l => Math.abs(l.y) <= 2 * Math.max(Math.abs(lo), Math.abs(hi)));
  for (const l of shown) { lo = Math.min(lo, l.y); hi = Math.max(hi, l.y); }
  if (!Number.isFinite(lo)) return;
  if (hi - lo < 1e-12) { lo -= 1; hi += 1; }
  const X = x => pad.l + (x - t0) / (t1 - t0) * w, Y = y => pad.t + (hi - y) / (hi - lo) * h;
  g.strokeStyle = '#ccc'; g.strokeRect(pad.l, pad.t, w, h);
  g.fillStyle = '#555';
  g.fillText(hi.toPrecision(3), 2, pad.t + 8); g.fillText(lo.toPrecision(3), 2, pad.t + h);
  g.fillText(t0.toFixed(2) + ' s', pad.l, cv.height - 4); g.fillText(t1.toFixed(2) + ' s', pad.l + w - 40, cv.height - 4);
  for (const l of shown) {
    g.strokeStyle = l.color; g.setLineDash([4, 3]); g.beginPath();
    g.moveTo(pad.l, Y(l.y)); g.lineTo(pad.l + w, Y(l.y)); g.stroke(); g.setLineDash([]);
  }
  series.forEach((s, k) => {
    g.strokeStyle = s.color || (colored || series.length > 1 ? COLORS[k % COLORS.length] : COLORS[0]);
    g.lineWidth = 1.5; g.beginPath();
    s.y.forEach((y, i) => { const x = X((s.t || t)[i]); i ? g.lineTo(x, Y(y)) : g.moveTo(x, Y(y)); });
    g.stroke();
  });
}

// One lane per null-space term: filled where the term was added.
function drawTerms(cv, t, terms, names) {
  const g = cv.getContext('2d');
  g.clearRect(0, 0, cv.width, cv.height);
  g.fillStyle = '#222'; g.font = '12px system-ui'; g.fillText('null-space terms added', 70, 12);
  if (!t.length || !names.length) return;
  const pad = 70, w = cv.width - pad - 8, lane = (cv.height - 30) / names.length;
  const t0 = t[0], t1 = Math.max(t[t.length - 1], t0 + 1e-9);
  names.forEach((name, k) => {
    const y = 18 + k * lane;
    g.fillStyle = '#555'; g.fillText(name, 4, y + lane / 2 + 4);
    g.fillStyle = COLORS[k % COLORS.length];
    for (let i = 0; i + 1 < t.length; i++)
      if (terms[i] & (1 << k)) {
        const x0 = pad + (t[i] - t0) / (t1 - t0) * w, x1 = pad + (t[i + 1] - t0) / (t1 - t0) * w;
        g.fillRect(x0, y + 2, Math.max(1, x1 - x0), lane - 4);
      }
  });
}

// ---- compare ------------------------------------------------------------

async function compareChecked() {
  const ids = [...$('jobs').tBodies[0].querySelectorAll('input:checked')].map(i => i.value).slice(0, COLORS.length);
  live.compare = [];
  for (const id of ids) {
    const r = await getJson('/api/jobs/' + encodeURIComponent(id) + '/result?points=500');
    live.compare.push({ job: id, summary: r.summary || {}, t: (r.columns || {}).t || [], h: (r.columns || {}).h || [] });
  }
  $('compare').tBodies[0].replaceChildren(...live.compare.map((c, k) => {
    const tr = document.createElement('tr');
    const fi = c.summary.first_impact || {};
    const peak = (c.summary.peak_abs_tau || []).reduce((a, b) => Math.max(a, b), 0);
    [c.job, c.summary.end_reason || '', fi.impulse, fi.h, peak].forEach((v, i) => {
      const td = document.createElement('td');
      td.textContent = typeof v === 'number' ? v.toPrecision(6) : (v === undefined ? '—' : v);
      if (i === 0) td.style.color = COLORS[k % COLORS.length];
      if (i > 1) td.className = 'num';
      tr.append(td);
    });
    return tr;
  }));
  const cv = $('compare-chart');
  const all = live.compare.flatMap(c => c.t);
  drawChart(cv, 'H(t) of the compared jobs', all.length ? [Math.min(...all), Math.max(...all)] : [],
            live.compare.map((c, k) => ({ t: c.t, y: c.h, color: COLORS[k % COLORS.length] })));
}

// ---- start --------------------------------------------------------------

$('sweep-filter').addEventListener('change', renderJobs);
$('compare-button').addEventListener('click', () => compareChecked().catch(showError));
const fromHash = new URLSearchParams(location.hash.slice(1)).get('job');
loadJobs().then(() => {
  if (fromHash) { live.follow = false; return select(fromHash); }
  const running = [...live.jobs.values()].find(j => j.state === 'running');
  if (running) return select(running.job_id);
  connect();
}).catch(e => { showError(e); connect(); });
requestAnimationFrame(draw);
