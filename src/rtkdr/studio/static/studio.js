// rtkdr studio page: parameters, background runs, four tracks, epoch debugger, video in sync with the cursor.
// Times on the page are seconds since V.t0_unix_s (the drive clock of the earliest track sample).
(function () {
  'use strict';
  const $ = (id) => document.getElementById(id);
  // offline tool: no plotly cloud/share button, no link out (helper C, issue 27.1; reuse window.rtkdrPlotConfig for new plots)
  const CONFIG = {displaylogo: false, responsive: true, scrollZoom: true, showLink: false, showSendToCloud: false,
    showEditInChartStudio: false, plotlyServerURL: '', modeBarButtonsToRemove: ['sendChartToCloud', 'sendDataToCloud', 'editInChartStudio']};
  window.rtkdrPlotConfig = CONFIG;
  const S = {drive: 0, params: [], V: null, epoch: null, rejected: [], rejectPos: -1, fromVideo: false, t0click: null};
  window.rtkdrStudio = S;
  // for runs.js (run history, baseline, difference plot, the URL's parameters): S.api, S.edits, S.setEdits, S.loadView

  // ---------- helpers
  // the start's token (the URL rtkdr studio printed: /?token=...) goes with every API call; without it the server answers
  // 403 (helper C, issue 27.1: keep every fetch of the page going through api(), or add the x-rtkdr-token header)
  const TOKEN = new URLSearchParams(location.search).get('token') || '';
  async function api(method, url, body) {
    const opt = {method: method, headers: {'content-type': 'application/json', 'x-rtkdr-token': TOKEN}};
    if (body !== undefined) opt.body = JSON.stringify(body);
    const r = await fetch(url, opt);
    const ct = r.headers.get('content-type') || '';
    const data = ct.includes('json') ? await r.json() : await r.text();
    if (!r.ok) throw new Error((data && data.error) || ('HTTP ' + r.status));
    return data;
  }
  S.api = api;  // epochs.js and plots.js fetch through it too (the token)
  function fmt(v, nd) { return (v === null || v === undefined) ? '-' : (typeof v === 'number' ? v.toFixed(nd === undefined ? 3 : nd) : String(v)); }
  function esc(s) { return String(s).replace(/[&<>"]/g, (c) => ({'&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;'}[c])); }
  function status(text) { $('status').textContent = text; }

  // ---------- parameters
  function edits() {
    const out = {};
    document.querySelectorAll('#params [data-key]').forEach((el) => {
      if (el.value.trim() !== el.dataset.default) out[el.dataset.key] = el.value.trim();
    });
    return out;
  }
  function renderParams(sections) {
    const box = $('params');
    box.innerHTML = '';
    sections.forEach((sec) => {
      const d = document.createElement('details');
      d.className = 'section';
      d.dataset.section = sec.section;
      let rows = '';
      sec.keys.forEach((k) => {
        rows += '<tr data-row="' + esc(k.key) + '"><td class="key">' + esc(k.key) + '<div class="meta">' + esc(k.doc) + '</div></td>' +
          // a choice ("a | b | c") is a dropdown (helper D, issue 27.5); anything else a text field checked as --set is
          (/^[a-z_][a-z0-9_]*( \| [a-z_][a-z0-9_]*)+$/.test(k.range || '') ?
            '<td><select data-key="' + esc(k.key) + '" data-default="' + esc(k.default) + '" title="default ' + esc(k.default) + '">' +
              k.range.split(' | ').map((c) => '<option' + (c === k.value ? ' selected' : '') + '>' + esc(c) + '</option>').join('') + '</select>' :
            '<td><input data-key="' + esc(k.key) + '" data-default="' + esc(k.default) + '" value="' + esc(k.value) + '" title="default ' + esc(k.default) + '">') +
          '<div class="meta">' + esc(k.unit || '') + (k.range ? ' ' + esc(k.range) : '') + '</div></td></tr>';
      });
      d.innerHTML = '<summary>[' + esc(sec.section) + '] <span class="meta">' + esc(sec.doc || '') + '</span></summary><table class="keys"><tbody>' + rows + '</tbody></table>';
      box.appendChild(d);
    });
    box.querySelectorAll('[data-key]').forEach((el) => el.addEventListener('change', checkEdits));
  }
  function setEdits(map) {
    document.querySelectorAll('#params [data-key]').forEach((el) => {
      el.value = (el.dataset.key in map) ? map[el.dataset.key] : el.dataset.default;
    });
    return checkEdits();
  }
  async function checkEdits() {
    const e = edits();
    document.querySelectorAll('#params [data-key]').forEach((el) => {
      el.classList.toggle('edited', el.dataset.key in e);
      el.classList.remove('invalid');
    });
    try {
      const r = await api('POST', '/api/params/check', {edits: e});
      $('param-error').textContent = '';
      $('diff').querySelector('tbody').innerHTML = r.diff.map((d) => '<tr><td>' + esc(d.key) + '</td><td>' + esc(d.default) + '</td><td>&rarr; ' + esc(d.value) + ' ' + esc(d.unit) + '</td></tr>').join('') ||
        '<tr><td>(the defaults)</td></tr>';
      return true;
    } catch (err) {
      $('param-error').textContent = err.message;
      Object.keys(e).forEach((k) => { if (err.message.includes("'" + k + "'") || err.message.includes(k + ' ')) document.querySelector('#params [data-key="' + k + '"]').classList.add('invalid'); });
      return false;
    }
  }
  $('param-filter').addEventListener('input', () => {
    const q = $('param-filter').value.toLowerCase();
    document.querySelectorAll('#params tr[data-row]').forEach((tr) => { tr.style.display = !q || tr.textContent.toLowerCase().includes(q) ? '' : 'none'; });
    document.querySelectorAll('#params details').forEach((d) => { d.open = !!q; });
  });
  $('params-reset').addEventListener('click', () => setEdits({}));
  $('preset-save').addEventListener('click', async () => {
    try {
      const text = await api('POST', '/api/preset', {edits: edits()});
      const a = document.createElement('a');
      a.href = URL.createObjectURL(new Blob([text], {type: 'application/toml'}));
      a.download = 'rtkdr-params.toml';
      a.click();
    } catch (err) { $('param-error').textContent = err.message; }
  });
  $('preset-file').addEventListener('change', async (ev) => {
    const f = ev.target.files[0];
    if (!f) return;
    try {
      const r = await api('POST', '/api/preset/load', {toml: await f.text(), name: f.name});
      await setEdits(r.edits);
    } catch (err) { $('param-error').textContent = err.message; }
    ev.target.value = '';
  });

  // ---------- jobs
  async function waitJob(job) {
    while (job.status === 'queued' || job.status === 'running') {
      $('progress').value = job.progress;
      // the phase (helper D, issue 27.4): state.py gives the replay 0..0.9 of the bar and the evaluation the last tenth
      const phase = job.status === 'queued' ? 'queued' : (job.kind === 'run' && job.progress >= 0.9 ? 'evaluate' : 'run');
      status(phase + ': ' + job.label + (job.message && phase !== 'evaluate' ? ' (' + job.message + ')' : ''));
      await new Promise((r) => setTimeout(r, 40));
      job = await api('GET', '/api/jobs/' + job.job_id);
    }
    $('progress').value = job.status === 'done' ? 1 : 0;
    if (job.status === 'failed') throw new Error(job.error);
    if (job.status === 'cancelled') throw new Error(job.message || 'cancelled');
    return job;
  }
  async function runCurrent() {
    if ($('run').disabled) return;
    $('run').disabled = true;  // at once: a double-click runs once (helper C, 27.2; the server refuses a second run of a drive: 409)
    if (!(await checkEdits())) { status('fix the parameters first'); $('run').disabled = false; return; }
    const t0 = performance.now();
    try {
      const job = await waitJob(await api('POST', '/api/run', {drive: S.drive, edits: edits()}));
      status('draw: run ' + job.result.run_id);
      await loadView();
      const dt = (performance.now() - t0) / 1000;
      S.lastCycleS = dt;
      $('cycle-time').textContent = 'change-run-look: ' + dt.toFixed(2) + ' s (run ' + job.result.run_wall_s + ' s)';
      status('run ' + job.result.run_id + ' done');
    } catch (err) { status('run failed: ' + err.message); }
    $('run').disabled = false;
  }
  async function runAll() {
    if (!(await checkEdits())) { status('fix the parameters first'); return; }
    $('run-all').disabled = true;
    try {
      await waitJob(await api('POST', '/api/run_all', {edits: edits()}));
      renderRunAll((await api('GET', '/api/run_all')).rows);
      await loadView();  // run all's result is the shown drive's current run
      status('run all done');
    } catch (err) { status('run all failed: ' + err.message); }
    $('run-all').disabled = false;
  }
  $('run').addEventListener('click', runCurrent);
  $('run-all').addEventListener('click', runAll);

  function renderRunAll(rows) {
    if (window.rtkdrRuns) return window.rtkdrRuns.renderRunAll(rows);  // runs.js: labels, change column, sort
    if (!rows.length) return;
    const metrics = Object.keys(rows[0].new);
    let h = '<tr><th>drive</th>' + metrics.map((m) => '<th>' + esc(m) + ' old</th><th>new</th>').join('') + '</tr>';
    rows.forEach((r) => {
      h += '<tr data-drive="' + esc(r.drive) + '"><td>' + esc(r.drive) + (r.ok ? '' : ' <span class="error">' + esc(r.error) + '</span>') + '</td>';
      metrics.forEach((m) => {
        const o = r.old[m], n = r.new[m];
        let cls = '';
        if (o !== null && n !== null && o !== undefined && Math.abs(n - o) > 1e-9) cls = ((n < o) === (m !== 'coverage')) ? 'better' : 'worse';
        h += '<td>' + fmt(o) + '</td><td class="' + cls + '">' + fmt(n) + '</td>';
      });
      h += '</tr>';
    });
    $('run-all-table').querySelector('tbody').innerHTML = h;
  }

  // ---------- the view
  function renderMetrics(rows) {
    $('metrics').querySelector('tbody').innerHTML = rows.map((r) =>
      '<tr data-metric="' + esc(r.metric) + '"><td>' + esc(r.label) + '</td><td>' + fmt(r.previous) + '</td><td class="cur">' + fmt(r.current) + '</td>' +
      '<td class="' + r.verdict + '">' + (r.change === null ? '-' : (r.change > 0 ? '+' : '') + r.change.toFixed(3)) + (r.verdict ? ' ' + r.verdict : '') + '</td></tr>').join('');
  }
  async function loadView() {
    const V = await api('GET', '/api/view/' + S.drive);
    if (window.rtkdrPlots) { window.rtkdrPlots.unpack(V); window.rtkdrPlots.colourKey(V); }  // typed arrays (figures.py pack); the colours' key
    S.V = V;
    ['plan', 'lateral'].forEach((id) => {
      const f = V.figures[id];
      Plotly.react(id, f.data, f.layout, CONFIG);
      if (window.rtkdrPlots) window.rtkdrPlots.hideShapeCursor(id);  // plots.js draws the cursor over the plot
    });
    S.internalsRun = null;
    if ($('internals-box').open) loadInternals();
    bindClicks();
    const slider = $('cursor');
    slider.max = V.t_end_s;
    renderMetrics(V.metrics);
    const cur = V.runs.current;
    $('run-notes').textContent = cur ? ('current run ' + cur.run_id + ' (' + cur.wall_s + ' s), overrides ' + JSON.stringify(cur.overrides) +
      '\n' + cur.notes.join('\n') + '\nfixes not applied: ' + JSON.stringify(cur.rejections)) : 'not run yet: press run';
    setupRejected(V.rejected);
    if (window.rtkdrEpochs) await window.rtkdrEpochs.loadTable(S);
    setupVideo(V.video);
    if (S.epoch) await selectEpoch(S.epoch.t_s, false);
    setCursor(parseFloat(slider.value) || 0);
    document.body.dataset.viewRun = cur ? cur.run_id : 0;
  }

  // the internal variables: the largest figure, fetched only while its panel is open
  async function loadInternals() {
    const cur = S.V && S.V.runs.current ? S.V.runs.current.run_id : 0;
    if (S.internalsRun === cur) return;
    const r = await api('GET', '/api/internals/' + S.drive);
    S.internalsRun = r.run_id;
    if (window.rtkdrPlots) window.rtkdrPlots.unpackFigure(r.figure);  // typed arrays (figures.py pack)
    await Plotly.react('internals', r.figure.data, r.figure.layout, CONFIG);
    bindClicks();
    setCursor(parseFloat($('cursor').value) || 0);
  }
  $('internals-box').addEventListener('toggle', () => { if ($('internals-box').open) loadInternals(); });

  // ---------- cursor
  function bisect(t, x) { let lo = 0, hi = t.length - 1; if (!t.length || t[0] > x) return -1; while (lo < hi) { const m = (lo + hi + 1) >> 1; if (t[m] <= x) lo = m; else hi = m - 1; } return lo; }
  function at(tr, x) {
    const i = bisect(tr.t, x);
    if (i < 0 || i >= tr.t.length - 1) return null;
    const a = tr.t[i], b = tr.t[i + 1];
    if (b - a > tr.gap_s || tr.x[i] === null || tr.x[i + 1] === null) return null;
    const w = b > a ? (x - a) / (b - a) : 0;
    return {x: tr.x[i] + w * (tr.x[i + 1] - tr.x[i]), y: tr.y[i] + w * (tr.y[i + 1] - tr.y[i])};
  }
  function interp(t, v, x) { const i = bisect(t, x); if (i < 0 || i >= t.length - 1) return null; return v[i] + (x - t[i]) / (t[i + 1] - t[i]) * (v[i + 1] - v[i]); }
  function moveLine(id, xval) {
    if (window.rtkdrPlots) return window.rtkdrPlots.line(id, xval);  // an overlay: no redraw of the plot
    const div = $(id);
    if (!div || !div.layout) return;
    const n = (div.layout.shapes || []).length;
    if (!n) return;
    const u = {};
    u['shapes[' + (n - 1) + '].x0'] = xval; u['shapes[' + (n - 1) + '].x1'] = xval; u['shapes[' + (n - 1) + '].visible'] = xval !== null;
    Plotly.relayout(div, u);
  }
  function setCursor(x, fromVideo) {
    const V = S.V;
    if (!V) return;
    x = Math.max(0, Math.min(V.t_end_s, x));
    $('cursor').value = x;
    $('cursor-time').textContent = x.toFixed(2) + ' s';
    const xs = [], ys = [];
    let centre = null;
    V.tracks.forEach((tr) => { const p = at(tr, x); xs.push([p ? p.x : null]); ys.push([p ? p.y : null]); if (p && tr.name === 'current run') centre = p; });
    if (window.rtkdrPlots) window.rtkdrPlots.markers('plan', V.tracks.map((tr, k) => ({name: tr.name, x: xs[k][0], y: ys[k][0]})));
    else Plotly.restyle('plan', {x: xs, y: ys}, V.cursor_traces);
    if ($('follow').checked && centre) {
      const L = $('plan').layout, hx = (L.xaxis.range[1] - L.xaxis.range[0]) / 2, hy = (L.yaxis.range[1] - L.yaxis.range[0]) / 2;
      Plotly.relayout('plan', {'xaxis.range': [centre.x - hx, centre.x + hx], 'yaxis.range': [centre.y - hy, centre.y + hy]});
    }
    moveLine('lateral', V.ref_distance ? interp(V.ref_distance.t, V.ref_distance.d, x) : null);
    moveLine('internals', x);
    if (window.rtkdrPlots) window.rtkdrPlots.videoHint(V, x);  // says when the cursor is outside the video
    const video = $('video');
    if (!fromVideo && V.video && video.readyState >= 1) {
      const vt = V.t0_unix_s + x - V.video.start_t_s;
      if (vt >= 0 && (!isFinite(video.duration) || vt <= video.duration) && Math.abs(video.currentTime - vt) > 0.02) video.currentTime = vt;
    }
  }
  $('cursor').addEventListener('input', () => setCursor(parseFloat($('cursor').value)));
  // play: with a video the video plays and drives the cursor (timeupdate); without one a timer steps it
  let timer = null;
  $('play').addEventListener('click', () => {
    const video = $('video');
    if (S.V && S.V.video && video.readyState >= 1) {
      if (video.paused) video.play(); else video.pause();
      return;
    }
    if (window.rtkdrPlots) { window.rtkdrPlots.toggle(() => parseFloat($('cursor').value), setCursor, () => (S.V ? S.V.t_end_s : null)); return; }
    if (timer) { clearInterval(timer); timer = null; return; }
    timer = setInterval(() => { const x = parseFloat($('cursor').value) + 0.1; if (!S.V || x > S.V.t_end_s) { clearInterval(timer); timer = null; return; } setCursor(x); }, 100);
  });

  // ---------- video (both ways: scrub the video -> cursor; cursor -> video)
  function setupVideo(v) {
    const video = $('video');
    if (!v) { video.removeAttribute('src'); video.style.display = 'none'; $('video-note').style.display = ''; return; }
    video.style.display = ''; $('video-note').style.display = 'none';
    if (video.dataset.url !== v.url) { video.dataset.url = v.url; video.src = v.url; }
  }
  function fromVideo() {
    const V = S.V;
    if (!V || !V.video) return;
    setCursor(V.video.start_t_s + $('video').currentTime - V.t0_unix_s, true);
  }
  $('video').addEventListener('seeked', fromVideo);
  $('video').addEventListener('timeupdate', fromVideo);
  // timeupdate comes ~4 times a second: while playing, follow every frame
  $('video').addEventListener('play', () => {
    const step = () => { if (!$('video').paused) { fromVideo(); requestAnimationFrame(step); } };
    requestAnimationFrame(step);
  });

  // ---------- clicks: a GNSS fix -> its epoch; anything else -> the cursor
  function bindClicks() {
    ['plan', 'lateral', 'internals'].forEach((id) => {
      const div = $(id);
      if (div.dataset.bound || !div.on) return;
      div.dataset.bound = '1';
      div.on('plotly_click', (ev) => {
        const pt = ev.points && ev.points[0];
        if (!pt) return;
        let t = null;
        if (id === 'internals') t = pt.x;
        else { const c = pt.customdata; t = Array.isArray(c) ? parseFloat(c[0]) : (typeof c === 'number' ? c : null); }
        if (t === null || !isFinite(t)) return;
        const name = (pt.data && pt.data.name) || '';
        if (id === 'plan' && name.startsWith('GNSS')) selectEpoch(S.V.t0_unix_s + t, true);
        else setCursor(t);
      });
    });
  }

  // ---------- epoch debugger
  async function selectEpoch(t_s, moveCursor) {
    return window.rtkdrEpochs.select(S, t_s, moveCursor, setCursor);  // epochs.js: the engine's record of the fix
  }
  function setupRejected(list) {
    S.rejectedAll = list;
    const sel = $('reject-reason');
    const keep = sel.value;
    const reasons = [...new Set(list.map((r) => r.reason))];
    sel.innerHTML = '<option value="">any reason (' + list.length + ')</option>' + reasons.map((r) => '<option value="' + esc(r) + '">' + esc(r) + ' (' + list.filter((x) => x.reason === r).length + ')</option>').join('');
    sel.value = reasons.includes(keep) ? keep : '';
    filterRejected();
  }
  function filterRejected() {
    const want = $('reject-reason').value;
    S.rejected = S.rejectedAll.filter((r) => !want || r.reason === want);
    S.rejectPos = -1;
    $('reject-count').textContent = S.rejected.length + ' fixes';
  }
  function stepRejected(d) {
    if (!S.rejected.length) return;
    S.rejectPos = (S.rejectPos + d + S.rejected.length) % S.rejected.length;
    $('reject-count').textContent = (S.rejectPos + 1) + ' of ' + S.rejected.length;
    selectEpoch(S.rejected[S.rejectPos].t_s, true);
  }
  $('reject-reason').addEventListener('change', filterRejected);
  if (window.rtkdrEpochs) window.rtkdrEpochs.bind(S, setCursor);
  $('reject-prev').addEventListener('click', () => stepRejected(-1));
  $('reject-next').addEventListener('click', () => stepRejected(1));

  Object.assign(S, {api: api, edits: edits, setEdits: setEdits, loadView: loadView, status: status});

  // ---------- start
  $('drive-select').addEventListener('change', async () => { S.drive = parseInt($('drive-select').value, 10); S.epoch = null; await loadView(); });
  (async function start() {
    const drives = await api('GET', '/api/drives');
    $('drive-select').innerHTML = drives.map((d) => '<option value="' + d.id + '">' + esc(d.name) + (d.video ? ' (video)' : '') + '</option>').join('');
    renderParams((await api('GET', '/api/params')).sections);
    if (window.rtkdrRuns) await window.rtkdrRuns.restore();  // runs.js: the drive and the edits from the URL (a reload keeps them)
    await checkEdits();
    await loadView();
    status('ready');
    document.body.dataset.ready = '1';
  })().catch((err) => status('error: ' + err.message));
})();
