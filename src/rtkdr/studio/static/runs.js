// rtkdr studio: runs you can compare (issue 27.2). The run history of the shown drive (each run's parameter diff, time,
// metrics), a pinned baseline, the difference plot (|lateral| of current minus baseline), axes refitted when the runs
// shown change, the parameters and the drive in the URL (a reload keeps them), cancel, the run-all table (labels,
// change column, sort). studio.js calls window.rtkdrRuns.restore() at start and .renderRunAll(rows); the rest follows
// the page: a new view is seen through body[data-view-run], a new check of the edits through the #diff table.
(function () {
  'use strict';
  const $ = (id) => document.getElementById(id);
  const S = () => window.rtkdrStudio;
  const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({'&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;'}[c]));
  const num = (v, nd) => (v === null || v === undefined || !isFinite(v)) ? '-' : Number(v).toFixed(nd === undefined ? 3 : nd);
  const R = {runs: null, pair: '', sort: {key: null, dir: 1}, rows: [], labels: {}, better: {}};
  window.rtkdrRuns = R;

  // ---------- the page's new parts (built here: studio.html stays as it is)
  function build() {
    const cancel = document.createElement('button');
    cancel.id = 'cancel'; cancel.type = 'button'; cancel.textContent = 'cancel';
    cancel.title = 'cancel the run (or run all) of this drive that is queued or running';
    $('run-all').after(cancel);
    cancel.addEventListener('click', cancelRun);
    const box = document.createElement('div');
    box.id = 'runs-box';
    box.innerHTML = '<h4>Difference: |lateral error| of the current run minus the baseline\'s <span id="difference-note" class="note"></span></h4>' +
      '<div id="difference" class="panel"></div>' +
      '<h4>Runs of this drive <span class="note">(newest first; pin one as the baseline every panel compares with)</span></h4>' +
      '<div id="runs-note" class="note"></div><table id="runs-table"><thead></thead><tbody></tbody></table>';
    $('lateral').after(box);
  }

  async function cancelRun() {
    try {
      const j = await S().api('POST', '/api/cancel', {drive: S().drive});
      S().status('cancelling ' + j.label + ' (job ' + j.job_id + ')');
    } catch (err) { S().status('cancel: ' + err.message); }
  }

  // ---------- the URL: #drive=N&edits={...}; written on every checked edit and drive change, read at start
  function writeUrl() {
    const s = S();
    if (!s || !s.edits) return;
    const e = s.edits();
    const h = 'drive=' + s.drive + (Object.keys(e).length ? '&edits=' + encodeURIComponent(JSON.stringify(e)) : '');
    if (location.hash.slice(1) !== h) history.replaceState(null, '', location.pathname + location.search + '#' + h);
  }
  R.restore = async function () {
    const q = new URLSearchParams(location.hash.slice(1));
    const s = S();
    const d = parseInt(q.get('drive'), 10);
    const sel = $('drive-select');
    if (isFinite(d) && [...sel.options].some((o) => o.value === String(d))) { s.drive = d; sel.value = String(d); }
    let e = {};
    try { e = JSON.parse(q.get('edits') || '{}'); } catch (err) { s.status('the URL\'s edits are not JSON: ignored'); }
    if (e && typeof e === 'object' && Object.keys(e).length) await s.setEdits(e);
  };

  // ---------- the run history and the difference plot, after every new view
  async function refresh() {
    const s = S();
    let r;
    try { r = await s.api('GET', '/api/runs/' + s.drive); } catch (err) { $('runs-note').textContent = err.message; return; }
    R.runs = r;
    renderHistory(r);
    const pair = s.drive + ':' + r.current_run_id + ':' + r.baseline_run_id;
    const changed = pair !== R.pair;
    R.pair = pair;
    drawDifference(r.difference, changed);
    // axes fitted to the runs shown: a new current/baseline pair drops the zoom kept from the runs before
    if (changed && $('lateral').layout) await Plotly.relayout('lateral', {'xaxis.autorange': true, 'yaxis.autorange': true});
    document.body.dataset.runsPair = pair;
  }

  function renderHistory(r) {
    const base = r.baseline_run_id, cur = r.current_run_id;
    $('runs-note').textContent = !r.history.length ? 'no run yet' :
      'current: run ' + cur + '; baseline: ' + (base === null ? 'none (one run so far)' : 'run ' + base + (r.pinned_run_id === base ? ' (pinned)' : ' (the run before; pin one to keep it)'));
    $('runs-table').querySelector('thead').innerHTML = '<tr><th>run</th><th>from</th><th>finished</th><th>took [s]</th>' +
      '<th>parameters (against the defaults)</th><th>against the baseline</th><th>lateral rms [m]</th><th>change</th><th></th></tr>';
    const baseRow = r.history.find((h) => h.run_id === base);
    const baseLat = baseRow ? baseRow.metrics.lat_rms_m : null;
    $('runs-table').querySelector('tbody').innerHTML = r.history.map((h) => {
      const role = h.run_id === cur ? 'current' : (h.run_id === base ? 'baseline' : '');
      const params = Object.entries(h.overrides).map(([k, v]) => esc(k) + ' = ' + esc(v)).join('<br>') || '(the defaults)';
      const diff = h.run_id === base ? '(the baseline)' : (base === null ? '-' :
        (h.diff_vs_baseline.map((d) => esc(d.key) + ': ' + esc(d.was) + ' &rarr; ' + esc(d.now)).join('<br>') || 'same parameters'));
      const lat = h.metrics.lat_rms_m;
      const ch = (baseLat !== null && baseLat !== undefined && lat !== null && lat !== undefined && h.run_id !== base) ? lat - baseLat : null;
      const cls = ch === null || Math.abs(ch) < 1e-9 ? '' : (ch < 0 ? 'better' : 'worse');
      const t = new Date(h.finished_unix_s * 1000).toLocaleTimeString();
      const pin = !h.kept ? '<span class="note">dropped</span>' : (r.pinned_run_id === h.run_id ?
        '<button type="button" data-unpin="1">unpin</button>' : '<button type="button" data-pin="' + h.run_id + '">pin as baseline</button>');
      return '<tr data-run="' + h.run_id + '" class="' + role + '"><td>' + h.run_id + (role ? ' <b>' + role + '</b>' : '') + '</td><td>' + esc(h.source) +
        '</td><td>' + esc(t) + '</td><td>' + num(h.wall_s, 2) + '</td><td>' + params + '</td><td>' + diff + '</td><td>' + num(lat) +
        '</td><td class="' + cls + '">' + (ch === null ? '-' : (ch > 0 ? '+' : '') + ch.toFixed(3) + (cls ? ' ' + cls : ' same')) + '</td><td>' + pin +
        ' <button type="button" data-load="' + h.run_id + '" title="put this run\'s parameters in the panel">load</button></td></tr>';
    }).join('');
  }

  async function pin(runId) {
    const s = S();
    try {
      await s.api('POST', '/api/baseline', {drive: s.drive, run_id: runId});
      await s.loadView();  // every panel: current vs the new baseline
    } catch (err) { s.status('baseline: ' + err.message); }
  }

  function drawDifference(d, refit) {
    const cfg = window.rtkdrPlotConfig;
    const note = $('difference-note');
    if (!d) {
      note.textContent = '(needs a baseline: run twice, or pin a run)';
      Plotly.react('difference', [], {height: 120, margin: {l: 60, r: 10, t: 10, b: 30}}, cfg);
      return;
    }
    note.textContent = '(run ' + d.current_run_id + ' minus run ' + d.baseline_run_id + '; below 0: the current run is closer to the reference' +
      (d.n_missing ? '; ' + d.n_missing + ' epochs without a position in either run left out' : '') + ')';
    const t0 = S().V ? S().V.t0_unix_s : 0;
    const trace = {x: d.distance_m, y: d.diff_m, customdata: d.t_s.map((t) => t - t0), mode: 'lines', name: 'current - baseline',
      line: {width: 1.3, color: '#444'}, fill: 'tozeroy', fillcolor: 'rgba(120,120,120,0.15)',
      hovertemplate: '%{x} m, t %{customdata:.2f} s<br>|lateral| current - baseline: %{y} m<extra></extra>'};
    const layout = {height: 220, margin: {l: 60, r: 10, t: 10, b: 40}, template: S().V && S().V.figures.lateral.layout.template,
      xaxis: {title: {text: 'reference cumulative distance [m]'}, autorange: true},
      yaxis: {title: {text: '|lat| current - baseline [m]'}, zeroline: true, autorange: true},
      uirevision: refit ? 'difference:' + R.pair : (($('difference').layout || {}).uirevision || R.pair), showlegend: false};
    Plotly.react('difference', [trace], layout, cfg);
  }

  document.addEventListener('click', (ev) => {
    const b = ev.target.closest && ev.target.closest('#runs-table button');
    if (!b) return;
    if (b.dataset.pin) pin(parseInt(b.dataset.pin, 10));
    else if (b.dataset.unpin) pin(null);
    else if (b.dataset.load) {
      const h = R.runs.history.find((x) => x.run_id === parseInt(b.dataset.load, 10));
      if (h) S().setEdits(h.overrides);
    }
  });

  // ---------- run all: the metrics' names as headers, before / after / change per metric, sortable
  R.renderRunAll = function (payload) {
    const rows = Array.isArray(payload) ? payload : payload.rows;
    if (!Array.isArray(payload)) { R.labels = payload.labels || {}; R.better = payload.better || {}; }
    R.rows = rows;
    if (!rows.length) return;
    if (!Object.keys(R.labels).length) {  // the metrics' names and directions come with the table (GET /api/run_all)
      S().api('GET', '/api/run_all').then((p) => R.renderRunAll(p)).catch((err) => S().status('run all: ' + err.message));
      return;
    }
    const metrics = Object.keys(rows[0].new);
    const col = (r, key) => {
      if (key === 'drive') return r.drive;
      const [m, what] = key.split('|');
      const o = r.old[m], n = r.new[m];
      if (what === 'old') return o; if (what === 'new') return n;
      return (o === null || n === null || o === undefined || n === undefined) ? null : n - o;
    };
    const sorted = rows.slice();
    if (R.sort.key) {
      sorted.sort((a, b) => {
        const x = col(a, R.sort.key), y = col(b, R.sort.key);
        if (x === y) return 0; if (x === null) return 1; if (y === null) return -1;
        return (x < y ? -1 : 1) * R.sort.dir;
      });
    }
    const arrow = (key) => R.sort.key === key ? (R.sort.dir > 0 ? ' &#9650;' : ' &#9660;') : '';
    let h = '<thead><tr><th rowspan="2" data-sort="drive">drive' + arrow('drive') + '</th>' +
      metrics.map((m) => '<th colspan="3">' + esc(R.labels[m] || m) + '</th>').join('') + '</tr><tr>' +
      metrics.map((m) => ['old', 'new', 'change'].map((w) => '<th data-sort="' + m + '|' + w + '">' +
        {old: 'before', new: 'after', change: 'change'}[w] + arrow(m + '|' + w) + '</th>').join('')).join('') + '</tr></thead><tbody>';
    sorted.forEach((r) => {
      h += '<tr data-drive="' + esc(r.drive) + '"><td>' + esc(r.drive) + (r.ok ? '' : ' <span class="error">' + esc(r.error) + '</span>') + '</td>';
      metrics.forEach((m) => {
        const ch = col(r, m + '|change');
        const dir = R.better[m] || '';
        let cls = '';
        if (ch !== null && Math.abs(ch) > 1e-9 && dir) cls = ((ch < 0) === (dir === 'lower')) ? 'better' : 'worse';
        h += '<td>' + num(r.old[m]) + '</td><td>' + num(r.new[m]) + '</td><td class="' + cls + '">' +
          (ch === null ? '-' : (ch > 0 ? '+' : '') + ch.toFixed(3) + (cls ? ' ' + cls : '')) + '</td>';
      });
      h += '</tr>';
    });
    $('run-all-table').innerHTML = h + '</tbody>';
  };
  document.addEventListener('click', (ev) => {
    const th = ev.target.closest && ev.target.closest('#run-all-table th[data-sort]');
    if (!th) return;
    const key = th.dataset.sort;
    R.sort = {key: key, dir: R.sort.key === key ? -R.sort.dir : 1};
    R.renderRunAll(R.rows);
  });

  // ---------- wiring
  build();
  new MutationObserver(() => { if (document.body.dataset.viewRun !== undefined) refresh(); })
    .observe(document.body, {attributes: true, attributeFilter: ['data-view-run']});
  new MutationObserver(writeUrl).observe($('diff'), {childList: true, subtree: true, characterData: true});
  $('drive-select').addEventListener('change', () => setTimeout(writeUrl, 0));
})();
