// rtkdr studio: the epoch debugger (issue 27.3). The engine's own record of why a fix was (not) applied, drawn on the
// plan, and the sortable table of the not-applied fixes. Every fetch goes through studio.js's api() (S.api: the token).
(function () {
  'use strict';
  const $ = (id) => document.getElementById(id);
  const OVERLAY = ['interval DR', 'interval DR: base fix', 'interval DR: fit fixes', 'interval DR: this fix', 'interval DR (fused heading)'];
  // one colour, one meaning (docs/studio.md, "Colours"): the debugger's overlay is orange; agree / disagree by symbol
  const DEBUG = '#ff7f0e';
  const T = {rows: [], sortKey: 't_s', sortDir: 1, runId: null};
  function fmt(v, nd) { return (v === null || v === undefined) ? '-' : (typeof v === 'number' ? v.toFixed(nd === undefined ? 3 : nd) : String(v)); }
  function esc(s) { return String(s).replace(/[&<>"]/g, (c) => ({'&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;'}[c])); }
  const compass = (a) => a === null ? '-' : ((90 - a * 180 / Math.PI + 360) % 360).toFixed(2) + ' deg';

  function draw(S, r) {
    const plan = $('plan');
    const drop = [];
    plan.data.forEach((tr, i) => { if ((tr.name || '').startsWith('interval DR')) drop.push(i); });
    if (drop.length) Plotly.deleteTraces(plan, drop);
    const bad = r.agrees === false;
    Plotly.addTraces(plan, [
      {x: r.path_east_m, y: r.path_north_m, mode: 'lines', name: OVERLAY[0], line: {color: DEBUG, width: 3}},
      {x: r.base_east_m === null ? [] : [r.base_east_m], y: r.base_north_m === null ? [] : [r.base_north_m], mode: 'markers', name: OVERLAY[1],
        marker: {symbol: 'square', size: 11, color: DEBUG}},
      {x: r.fit_points_east_m, y: r.fit_points_north_m, mode: 'markers', name: OVERLAY[2], marker: {symbol: 'circle-open', size: 9, color: DEBUG, line: {width: 2}}},
      {x: [r.east_m], y: [r.north_m], mode: 'markers', name: OVERLAY[3] + (r.agrees === null ? ' (not validated)' : bad ? ' (disagrees)' : ' (agrees)'),
        marker: {symbol: bad ? 'x' : (r.agrees === null ? 'star-open' : 'star'), size: 14, color: DEBUG, line: {width: 2, color: DEBUG}}},
      {x: r.path_fused_east_m, y: r.path_fused_north_m, mode: 'lines', name: OVERLAY[4], line: {color: DEBUG, width: 2, dash: 'dot'}},
    ]);
    if ($('zoom-epoch').checked) {
      const xs = r.path_east_m.concat(r.fit_points_east_m, r.path_fused_east_m, [r.east_m]), ys = r.path_north_m.concat(r.fit_points_north_m, r.path_fused_north_m, [r.north_m]);
      const cx = (Math.min(...xs) + Math.max(...xs)) / 2, cy = (Math.min(...ys) + Math.max(...ys)) / 2;
      const h = Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys)) * 0.7 + 3;
      Plotly.relayout(plan, {'xaxis.range': [cx - h, cx + h], 'yaxis.range': [cy - h, cy + h]});
    }
  }

  function text(S, r) {
    const t0 = S.V.t0_unix_s;
    const lines = [
      r.label,
      '',
      'fix t = ' + fmt(r.t_s - t0, 2) + ' s (index ' + r.index + ', fix type ' + r.fix + ')',
      'std ' + fmt(r.std_m, 2) + ' m: ' + r.std_source,
      'base: ' + r.base_kind + (r.base_age_s === null ? '' : ', ' + fmt(r.base_age_s, 2) + ' s earlier' +
        (r.base_t_s === null ? '' : ' (fix at t = ' + fmt(r.base_t_s - t0, 2) + ' s)')),
    ];
    if (r.fit_points) lines.push('base heading ' + compass(r.base_yaw_rad) + ' (compass, grid): a ' + r.fit_points + '-fix fit' +
      (r.fit_span_s === null ? '' : ' over ' + fmt(r.fit_span_s, 2) + ' s'));
    else if (r.base_yaw_rad !== null) lines.push('replayed heading ' + compass(r.base_yaw_rad) + ' (' + r.base_kind + ')');
    if (r.distance_m !== null) lines.push('replayed distance ' + fmt(r.distance_m, 2) + ' m');
    if (r.error_m !== null) lines.push('error ' + fmt(r.error_m) + ' m vs threshold ' + fmt(r.threshold_m) + ' m -> ' + (r.agrees ? 'agrees' : 'DISAGREES') +
      (r.error_fused_heading_m === null ? '' : ' (the worse of the GPS heading\'s and the fused heading\'s ' + compass(r.base_fused_yaw_rad) + ': ' + fmt(r.error_fused_heading_m) + ' m, dotted)'));
    lines.push('gate: ' + (r.gate_d2 === null ? 'not gated' : 'Mahalanobis^2 ' + fmt(r.gate_d2, 2) + ' vs ekf.gate_chi2 ' + r.gate_chi2));
    if (r.graph_weight !== null) lines.push('factor graph: ' + (r.graph_weight === 0 ? 'left out (refused by the front end)' :
      'residual ' + fmt(r.graph_residual_sigma, 2) + ' sigma, robust weight ' + fmt(r.graph_weight, 3)));
    lines.push('decision: ' + (r.trusted === null ? '-' : (r.trusted ? 'GNSS trusted' : 'GNSS not trusted')) + '; ' + (r.reason ? 'not applied: ' + r.reason : 'applied'));
    if (r.drawn_vs_engine_m !== null) lines.push('(the drawn path ends ' + fmt(r.drawn_vs_engine_m * 1000, 2) + ' mm from the engine\'s replay)');
    $('epoch-info').textContent = lines.concat(r.notes).join('\n');
    // the trust window: each epoch's error against its threshold (the engine's record)
    const w = r.window || [];
    $('epoch-window').innerHTML = w.length ? '<caption>trust window: ' + r.window_passed + ' of ' + r.window_needed + ' epochs agree</caption>' +
      '<tr><th>t [s]</th><th>error [m]</th><th>threshold [m]</th><th></th></tr>' + w.map((e) =>
        '<tr' + (e.index === r.index ? ' class="this"' : '') + '><td>' + fmt(e.t_s - t0, 2) + '</td><td>' + fmt(e.error_m) + '</td><td>' + fmt(e.threshold_m) +
        '</td><td>' + (e.error_m === null ? 'no base' : (e.passed ? 'agrees' : 'disagrees')) + '</td></tr>').join('') : '';
  }

  let selecting = 0;  // the newest request wins (a click while the view reloads: two selects in flight)
  async function select(S, t_s, moveCursor, setCursor) {
    const mine = ++selecting;
    let r;
    try { r = await S.api('GET', '/api/epoch/' + S.drive + '?t_s=' + t_s); } catch (err) { $('epoch-info').textContent = err.message; return; }
    if (mine !== selecting) return;
    S.epoch = r;
    draw(S, r);
    text(S, r);
    $('epoch').dataset.index = r.index;
    document.querySelectorAll('#fix-table tr.sel').forEach((tr) => tr.classList.remove('sel'));
    const row = document.querySelector('#fix-table tr[data-index="' + r.index + '"]');
    if (row) { row.classList.add('sel'); row.scrollIntoView({block: 'nearest'}); }
    if (moveCursor) setCursor(r.t_s - S.V.t0_unix_s);
  }

  // ---------- the table of the not-applied fixes: click a row to debug it, click a header to sort
  const COLS = [['t_s', 't [s]'], ['label', 'what happened'], ['error_m', 'error [m]'], ['threshold_m', 'thr [m]'], ['gate_d2', 'gate d2'], ['std_m', 'std [m]']];
  function renderTable(S) {
    const want = $('reject-reason').value;
    const rows = T.rows.filter((r) => !want || r.reason === want);
    const k = T.sortKey, d = T.sortDir;
    rows.sort((a, b) => { const x = a[k], y = b[k]; if (x === y) return a.t_s - b.t_s; if (x === null) return 1; if (y === null) return -1; return (x < y ? -1 : 1) * d; });
    const t0 = S.V.t0_unix_s;
    const head = '<thead><tr>' + COLS.map(([key, name]) => '<th data-key="' + key + '">' + name + (key === k ? (d > 0 ? ' &#9650;' : ' &#9660;') : '') + '</th>').join('') + '</tr></thead>';
    const body = rows.map((r) => '<tr data-index="' + r.index + '" data-t="' + r.t_s + '"><td>' + fmt(r.t_s - t0, 2) + '</td><td>' + esc(r.label) + '</td><td>' + fmt(r.error_m) +
      '</td><td>' + fmt(r.threshold_m) + '</td><td>' + fmt(r.gate_d2, 1) + '</td><td>' + fmt(r.std_m, 2) + (r.std_assumed ? ' <span class="assumed" title="the fix type\'s default: the receiver reported no std">assumed</span>' : '') + '</td></tr>').join('');
    $('fix-table').innerHTML = head + '<tbody>' + body + '</tbody>';
    $('fix-table-count').textContent = rows.length + ' not applied' + (want ? ' (' + want + ')' : '');
  }
  async function loadTable(S) {
    const cur = S.V && S.V.runs && S.V.runs.current;
    if (!cur) { T.rows = []; $('fix-table').innerHTML = ''; return; }
    if (T.runId === cur.run_id && T.drive === S.drive) { renderTable(S); return; }
    const r = await S.api('GET', '/api/fixes/' + S.drive);
    const c = r.columns, n = c.index.length;
    T.rows = [];
    for (let i = 0; i < n; i++) { const row = {}; Object.keys(c).forEach((k) => { row[k] = c[k][i]; }); T.rows.push(row); }
    T.runId = r.run_id; T.drive = S.drive;
    renderTable(S);
  }
  function bind(S, setCursor) {
    $('fix-table').addEventListener('click', (ev) => {
      const th = ev.target.closest('th');
      if (th) { const k = th.dataset.key; T.sortDir = T.sortKey === k ? -T.sortDir : 1; T.sortKey = k; renderTable(S); return; }
      const tr = ev.target.closest('tr[data-index]');
      if (tr) select(S, parseFloat(tr.dataset.t), true, setCursor);
    });
    $('reject-reason').addEventListener('change', () => renderTable(S));
  }
  window.rtkdrEpochs = {select: select, loadTable: loadTable, bind: bind, OVERLAY: OVERLAY};
})();
