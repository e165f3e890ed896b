// rtkdr studio: the time cursor drawn over the plots, not through them (issue 27.4). A Plotly.restyle / relayout of a
// plot of a 10-minute drive redraws all of it (0.8-1.2 s a step); markers and lines in an SVG laid over the plot area,
// placed with the axes' own data-to-pixel maps, cost well under a millisecond. Play advances the cursor by the wall
// clock (requestAnimationFrame), so it runs at real time whatever a frame costs.
(function () {
  'use strict';
  const NS = 'http://www.w3.org/2000/svg';
  const last = {};  // per plot: what was drawn, to redraw on zoom / pan / resize

  function overlay(gd) {
    let svg = gd.querySelector(':scope > svg.rtkdr-cursor');
    if (!svg) {
      svg = document.createElementNS(NS, 'svg');
      svg.setAttribute('class', 'rtkdr-cursor');
      gd.appendChild(svg);
      gd.on && gd.on('plotly_relayout', () => redraw(gd.id));
      gd.on && gd.on('plotly_afterplot', () => redraw(gd.id));
      if (gd.id === 'plan' && gd.on) gd.on('plotly_relayout', (ev) => detailSoon(gd, ev));
    }
    const L = gd._fullLayout;
    svg.setAttribute('width', L.width); svg.setAttribute('height', L.height);
    return svg;
  }
  function colourOf(gd, name) {
    const tr = (gd._fullData || []).find((t) => t.name === name);
    return tr ? ((tr.line && tr.line.color) || (tr.marker && tr.marker.color) || '#444') : '#444';
  }
  // markers: [{name, x, y}] in data units (x/y null: not shown)
  function markers(id, pts) {
    const gd = document.getElementById(id);
    if (!gd || !gd._fullLayout || !gd._fullLayout.xaxis) return;
    last[id] = {kind: 'markers', pts: pts};
    const L = gd._fullLayout, xa = L.xaxis, ya = L.yaxis, s = L._size;
    const svg = overlay(gd);
    while (svg.childNodes.length < pts.length) svg.appendChild(document.createElementNS(NS, 'circle'));
    pts.forEach((p, k) => {
      const c = svg.childNodes[k];
      const px = p.x === null ? NaN : s.l + xa.l2p(p.x), py = p.y === null ? NaN : s.t + ya.l2p(p.y);
      const inside = isFinite(px) && isFinite(py) && px >= s.l && px <= s.l + s.w && py >= s.t && py <= s.t + s.h;
      c.setAttribute('visibility', inside ? 'visible' : 'hidden');
      if (!inside) return;
      c.setAttribute('cx', px); c.setAttribute('cy', py); c.setAttribute('r', k === 0 ? 7 : 6);
      c.setAttribute('fill', colourOf(gd, p.name)); c.setAttribute('stroke', 'white'); c.setAttribute('stroke-width', 1.5);
      c.setAttribute('data-name', p.name);
    });
  }
  // a vertical line at x (data units of the bottom x axis; null: hidden) across the whole plot area
  function line(id, x) {
    const gd = document.getElementById(id);
    if (!gd || !gd._fullLayout || !gd._fullLayout.xaxis) return;
    last[id] = {kind: 'line', x: x};
    const L = gd._fullLayout, xa = L.xaxis, s = L._size;
    const svg = overlay(gd);
    let ln = svg.querySelector('line');
    if (!ln) { ln = document.createElementNS(NS, 'line'); ln.setAttribute('stroke', '#e377c2'); ln.setAttribute('stroke-width', 1.5); svg.appendChild(ln); }
    const px = x === null ? NaN : s.l + xa.l2p(x);
    const inside = isFinite(px) && px >= s.l && px <= s.l + s.w;
    ln.setAttribute('visibility', inside ? 'visible' : 'hidden');
    if (inside) { ln.setAttribute('x1', px); ln.setAttribute('x2', px); ln.setAttribute('y1', s.t); ln.setAttribute('y2', s.t + s.h); }
  }
  function redraw(id) {
    const d = last[id];
    if (!d) return;
    if (d.kind === 'markers') markers(id, d.pts); else line(id, d.x);
  }
  // the figure's own cursor shape (its last shape) is not moved any more: hidden once per draw
  function hideShapeCursor(id) {
    const gd = document.getElementById(id);
    const n = gd && gd.layout && (gd.layout.shapes || []).length;
    if (n && gd.layout.shapes[n - 1].name === 'cursor' && gd.layout.shapes[n - 1].visible !== false) {
      const u = {}; u['shapes[' + (n - 1) + '].visible'] = false; Plotly.relayout(gd, u);
    }
  }
  // play / pause without a video: the cursor follows the wall clock
  let playing = null;
  function toggle(get, set, end) {
    if (playing) { cancelAnimationFrame(playing.raf); playing = null; return false; }
    playing = {w: performance.now(), x: get()};
    const step = (now) => {
      if (!playing) return;
      const x = playing.x + (now - playing.w) / 1000;
      const e = end();
      if (e === null || x > e) { playing = null; return; }
      set(x);
      playing.raf = requestAnimationFrame(step);
    };
    playing.raf = requestAnimationFrame(step);
    return true;
  }
  // {dtype: 'f4', bdata: base64} (figures.py pack) -> a plain array, nan -> null (a gap, as the JSON lists had it)
  function decode(v) {
    if (!v || typeof v !== 'object' || Array.isArray(v) || !v.bdata) return v;
    const bin = atob(v.bdata), bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    const f = new Float32Array(bytes.buffer), out = new Array(f.length);
    for (let i = 0; i < f.length; i++) out[i] = isNaN(f[i]) ? null : f[i];
    return out;
  }
  function typed(v) {  // for plotly: a Float32Array (nan: a gap), no per-value work
    if (!v || typeof v !== 'object' || Array.isArray(v) || !v.bdata) return v;
    const bin = atob(v.bdata), bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Float32Array(bytes.buffer);
  }
  function unpackFigure(f) {
    (f.data || []).forEach((tr) => { ['x', 'y', 'customdata'].forEach((k) => { if (tr[k]) tr[k] = typed(tr[k]); }); });
    return f;
  }
  // zoomed in, the plan's traces are fetched again for the window at full resolution; zoomed out, the overview is back
  let detailTimer = null, detailSeq = 0;
  function detailSoon(gd, ev) {
    if (!ev || !Object.keys(ev).some((k) => k.startsWith('xaxis.') || k.startsWith('yaxis.'))) return;
    clearTimeout(detailTimer);
    detailTimer = setTimeout(() => detail(gd, ev), 200);
  }
  async function detail(gd, ev) {
    const S = window.rtkdrStudio, ov = S && S.overview;
    if (!ov || !S.api) return;
    const seq = ++detailSeq;
    if (ev['xaxis.autorange'] || ev['yaxis.autorange']) { restore(gd, ov); return; }
    const xr = gd._fullLayout.xaxis.range, yr = gd._fullLayout.yaxis.range;
    let r;
    try {
      r = await S.api('GET', '/api/plan_detail/' + S.drive + '?x0=' + xr[0] + '&x1=' + xr[1] + '&y0=' + yr[0] + '&y1=' + yr[1]);
    } catch (err) { return; }
    if (seq !== detailSeq || !S.V || !S.V.runs || !S.V.runs.current || r.run_id !== S.V.runs.current.run_id) return;
    const idx = Object.keys(r.traces).map(Number).filter((i) => i < ov.length);
    if (!idx.length) return;
    const upd = {x: [], y: [], customdata: []};
    idx.forEach((i) => { const t = r.traces[i]; upd.x.push(typed(t.x)); upd.y.push(typed(t.y)); upd.customdata.push(t.customdata === undefined ? ov[i].customdata : typed(t.customdata)); });
    S.detailShown = idx.length;
    Plotly.restyle(gd, upd, idx);
  }
  function restore(gd, ov) {
    const S = window.rtkdrStudio;
    if (!S.detailShown) return;
    const idx = ov.map((_, i) => i);
    Plotly.restyle(gd, {x: ov.map((t) => t.x), y: ov.map((t) => t.y), customdata: ov.map((t) => t.customdata)}, idx);
    S.detailShown = 0;
  }
  function unpack(V) {
    Object.values(V.figures || {}).forEach(unpackFigure);
    if (V.figures && V.figures.plan && window.rtkdrStudio) {  // the overview's arrays, to come back to after a zoom
      window.rtkdrStudio.overview = V.figures.plan.data.map((t) => ({x: t.x, y: t.y, customdata: t.customdata}));
      window.rtkdrStudio.detailShown = 0;
    }
    (V.tracks || []).forEach((tr) => { ['t', 'x', 'y'].forEach((k) => { tr[k] = decode(tr[k]); }); });
    if (V.ref_distance) { V.ref_distance.t = decode(V.ref_distance.t); V.ref_distance.d = decode(V.ref_distance.d); }
  }
  // the video panel says when the cursor is outside the video (a stale frame otherwise looks current)
  function videoHint(V, x) {
    const video = document.getElementById('video');
    let note = document.getElementById('video-outside');
    if (!note) {
      note = document.createElement('div');
      note.id = 'video-outside';
      note.setAttribute('role', 'status');
      video.insertAdjacentElement('afterend', note);
    }
    let text = '';
    if (V.video) {
      const start = V.video.start_t_s - V.t0_unix_s, dur = video.duration;
      if (x < start) text = 'no video at ' + x.toFixed(2) + ' s: it starts at ' + start.toFixed(2) + ' s (the frame shown is its first)';
      else if (isFinite(dur) && x > start + dur) text = 'no video at ' + x.toFixed(2) + ' s: it ended at ' + (start + dur).toFixed(2) + ' s (the frame shown is its last)';
    }
    note.textContent = text;
    note.style.display = text ? '' : 'none';
    video.classList.toggle('outside', !!text);
  }
  // what each colour means (figures.py COLOUR_KEY): one line under the controls
  function colourKey(V) {
    let box = document.getElementById('colour-key');
    if (!box) {
      box = document.createElement('div');
      box.id = 'colour-key';
      document.getElementById('controls').insertAdjacentElement('afterend', box);
    }
    box.innerHTML = 'colours: ' + (V.colour_key || []).map((k) => '<span class="key"><i style="background:' + k.colour + '"></i>' +
      String(k.meaning).replace(/[&<>"]/g, '') + '</span>').join(' ');
  }
  window.addEventListener('resize', () => Object.keys(last).forEach((id) => setTimeout(() => redraw(id), 0)));
  window.rtkdrPlots = {markers: markers, line: line, redraw: redraw, hideShapeCursor: hideShapeCursor, toggle: toggle, unpack: unpack, decode: decode, unpackFigure: unpackFigure, videoHint: videoHint, colourKey: colourKey};
})();
