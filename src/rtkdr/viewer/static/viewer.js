(function () {
  const D = JSON.parse(document.getElementById('viewer-data').textContent);
  const panels = ['plan'].concat(D.shape_panels);
  const slider = document.getElementById('cursor');
  const label = document.getElementById('cursor-time');
  const readout = document.getElementById('readout');
  const follow = document.getElementById('follow');
  const cursorIdx = D.cursor_traces.plan;

  function bisect(t, x) { // last index i with t[i] <= x (t ascending), -1 if none
    let lo = 0, hi = t.length - 1;
    if (!t.length || t[0] > x) return -1;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (t[mid] <= x) lo = mid; else hi = mid - 1; }
    return lo;
  }
  function at(tr, x) { // interpolated position; null across gaps or missing positions
    const i = bisect(tr.t, x);
    if (i < 0 || i >= tr.t.length - 1) {
      if (i === tr.t.length - 1 && tr.t[i] === x) return {x: tr.x[i], y: tr.y[i], i: i};
      return null;
    }
    const t0 = tr.t[i], t1 = tr.t[i + 1];
    if (t1 - t0 > tr.gap_s) return null;  // no position across an outage, as the evaluation does
    if (tr.x[i] === null || tr.x[i + 1] === null) return null;
    const w = t1 > t0 ? (x - t0) / (t1 - t0) : 0;
    return {x: tr.x[i] + w * (tr.x[i + 1] - tr.x[i]), y: tr.y[i] + w * (tr.y[i + 1] - tr.y[i]), i: i};
  }
  function interp(t, v, x) {
    const i = bisect(t, x);
    if (i < 0 || i >= t.length - 1) return null;
    const w = (x - t[i]) / (t[i + 1] - t[i]);
    return v[i] + w * (v[i + 1] - v[i]);
  }
  function laneAt(seq, x) { if (!seq) return ''; const i = bisect(seq.t, x); return i < 0 ? '' : (seq.lane[i] || '(none)'); }

  function moveLine(id, xval) {
    const div = document.getElementById(id);
    if (!div || !div.layout) return;
    const n = (div.layout.shapes || []).length;
    if (!n) return;
    const upd = {};
    upd['shapes[' + (n - 1) + '].x0'] = xval;
    upd['shapes[' + (n - 1) + '].x1'] = xval;
    upd['shapes[' + (n - 1) + '].visible'] = xval !== null;
    Plotly.relayout(div, upd);
  }

  function setCursor(x) {
    x = Math.max(0, Math.min(D.t_end_s, x));
    slider.value = x;
    label.textContent = x.toFixed(2) + ' s';
    const xs = [], ys = [], lines = [];
    let centre = null;
    D.tracks.forEach(function (tr) {
      const p = at(tr, x);
      xs.push([p ? p.x : null]); ys.push([p ? p.y : null]);
      if (p && (tr.name === D.follow || centre === null)) centre = p;
      let s = tr.name.padEnd(16) + (p ? ('E ' + p.x.toFixed(2).padStart(9) + '  N ' + p.y.toFixed(2).padStart(9)) : 'no position'.padEnd(25));
      if (tr.mode && p) s += '  mode ' + tr.mode[p.i];
      if (D.lanes) s += '  lane ' + laneAt(D.lanes[tr.name], x);
      lines.push(s);
    });
    readout.textContent = lines.join('\n');
    const plan = document.getElementById('plan');
    Plotly.restyle(plan, {x: xs, y: ys}, cursorIdx);
    if (follow.checked && centre) {
      const xr = plan.layout.xaxis.range, yr = plan.layout.yaxis.range;
      const hx = (xr[1] - xr[0]) / 2, hy = (yr[1] - yr[0]) / 2;
      Plotly.relayout(plan, {'xaxis.range': [centre.x - hx, centre.x + hx], 'yaxis.range': [centre.y - hy, centre.y + hy]});
    }
    D.shape_panels.forEach(function (id) {
      if (id === 'lateral') moveLine(id, D.ref_distance ? interp(D.ref_distance.t, D.ref_distance.d, x) : null);
      else moveLine(id, x);
    });
  }

  panels.forEach(function (id) {
    const fig = JSON.parse(document.getElementById('fig-' + id).textContent);
    Plotly.newPlot(id, fig.data, fig.layout, Object.assign({}, %CONFIG%));
  });
  // clicking a point moves the cursor: customdata holds t (plan, lateral), x is t on the time panels
  panels.forEach(function (id) {
    document.getElementById(id).on('plotly_click', function (ev) {
      const pt = ev.points && ev.points[0];
      if (!pt) return;
      let t = null;
      if (id === 'plan' || id === 'lateral') {
        const c = pt.customdata;
        t = Array.isArray(c) ? parseFloat(c[0]) : (typeof c === 'number' ? c : null);
      } else { t = pt.x; }
      if (t !== null && isFinite(t)) setCursor(t);
    });
  });
  slider.addEventListener('input', function () { setCursor(parseFloat(slider.value)); });
  let timer = null;
  document.getElementById('play').addEventListener('click', function () {
    if (timer) { clearInterval(timer); timer = null; return; }
    timer = setInterval(function () {
      const x = parseFloat(slider.value) + 0.5;
      if (x > D.t_end_s) { clearInterval(timer); timer = null; return; }
      setCursor(x);
    }, 100);
  });
  window.rtkdrViewer = {setCursor: setCursor, data: D};
  setCursor(0);
  document.getElementById('rtkdr-viewer').dataset.ready = '1';
})();
