/*
 * app.js -- the design page of `ctba serve`.
 *
 * The page is built from what the server says: the parameter catalogue (GET /api/params) gives
 * the controls (a slider where the catalogue gives a span, a number field with its unit for
 * every parameter), and each answer of POST /api/run gives the curves, the metrics, the modes
 * and the warnings, rendered from the lists the answer carries, so a metric or a warning the
 * model gains shows up here without a change.  A design is the set of overrides the user made
 * ("k_ty": "2100 N m/deg"), sent as typed; the server applies them exactly as --set.
 *
 * Two request channels run side by side: K&C + modes (fast) and the step steer (slower), each
 * with at most one request in flight; input that arrives meanwhile is sent, coalesced, when the
 * answer is in.  The time from the first input a request carries to the end of its redraw is
 * kept in ctba.stats (performance.now(), for the benchmark in bench/).  A pinned baseline (A/B)
 * keeps a design and its answers; its curves are drawn dashed and the tables show the change.
 */
'use strict';

(function () {
  const $ = (sel) => document.querySelector(sel);
  const el = (tag, attrs, ...kids) => {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === 'class') e.className = v;
      else if (k === 'text') e.textContent = v;
      else if (k.startsWith('data-')) e.setAttribute(k, v);
      else e[k] = v;
    }
    for (const k of kids) if (k != null) e.append(k);
    return e;
  };

  /* Typical-range bands on the K&C curves: which curve a metric is the slope of, and how
   * (docs/kc.md).  slope of COLUMN against the plotted abscissa = sign * scale * metric. */
  const BANDS = [
    { metric: 'bump.bump_steer_deg_per_m', test: 'bump', cols: { toe_l: 1, toe_r: 1 }, scale: 1e-3 },
    { metric: 'roll.roll_steer_deg_per_deg', test: 'roll', cols: { toe_r: 1, toe_l: -1 }, scale: 1 },
    { metric: 'roll.roll_camber_deg_per_deg', test: 'roll', cols: { camber_ground_r: 1, camber_ground_l: -1 }, scale: 1 },
    { metric: 'lateral.compliance_steer_deg_per_kN', test: 'lateral', cols: { toe_r: 1, toe_l: -1 }, scale: 0.5 },
    { metric: 'lateral.camber_compliance_deg_per_kN', test: 'lateral', cols: { camber_r: 1, camber_l: -1 }, scale: 0.5 },
    { metric: 'brake_left.compliance_steer_deg_per_kN.left', test: 'brake_left', cols: { toe_l: -1 }, scale: 1 },
    { metric: 'brake_right.compliance_steer_deg_per_kN.right', test: 'brake_right', cols: { toe_r: -1 }, scale: 1 },
  ];
  const STEP_DEFAULT = ['yaw_rate', 'lat_accel', 'roll', 'sideslip', 'toe_rl'];
  const COLORS = ['#1f6feb', '#d1242f', '#1a7f37', '#8250df', '#bf8700', '#0a7c86'];

  const ctba = {
    catalogue: null, info: {}, overrides: {}, charts: {}, stats: { kc: [], step: [], kcServer: [], stepServer: [] },
    baseline: null, measured: null, channels: {}, choice: {}, renders: { kc: 0, step: 0 },
  };
  window.ctba = ctba;

  const fmt = (v) => (typeof v === 'number' && Number.isFinite(v) ? String(Number(v.toPrecision(4))) : '\u2013');
  const fmtDelta = (v) => (typeof v === 'number' && Number.isFinite(v) ? (v > 0 ? '+' : '') + fmt(v) : '\u2013');

  /* ---- errors and status ---------------------------------------------------------------- */

  const errors = {};
  function setError(key, msg, field) {
    if (msg) errors[key] = { msg, field };
    else delete errors[key];
    const list = Object.values(errors);
    $('#error').hidden = !list.length;
    $('#error').textContent = [...new Set(list.map((e) => e.msg))].join('\n');   /* both channels refuse a bad design */
    document.querySelectorAll('.param.bad').forEach((p) => p.classList.remove('bad'));
    for (const e of list) {
      const m = /^params\.(\w+)/.exec(e.field || '');
      const row = m && document.querySelector(`.param[data-name="${m[1]}"]`);
      if (row) row.classList.add('bad');
    }
  }

  function status() {
    const f = ctba.channels.fast, s = ctba.channels.slow;
    const part = (c, name) => (c && c.lastMs != null ? `${name} ${c.lastMs.toFixed(0)} ms (server ${c.serverMs.toFixed(0)} ms)` : '');
    $('#status').textContent = [part(f, 'K&C + modes'), part(s, 'step steer')].filter(Boolean).join(' \u00b7 ');
  }

  /* ---- values and units ----------------------------------------------------------------- */

  const unitText = (u) => (u === '1' ? '' : u);
  const sliderValue = (sl, pos) => (sl.log ? sl.min * Math.pow(sl.max / sl.min, pos / 1000) : sl.min + ((sl.max - sl.min) * pos) / 1000);
  const sliderPos = (sl, v) => {
    const p = sl.log ? (1000 * Math.log(v / sl.min)) / Math.log(sl.max / sl.min) : (1000 * (v - sl.min)) / (sl.max - sl.min);
    return Math.max(0, Math.min(1000, Math.round(p)));
  };
  /* An override as sent: a number typed alone is in the display unit. */
  function overrideText(p, typed) {
    const t = typed.trim();
    if (/^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/.test(t) && unitText(p.display_unit)) return `${t} ${p.display_unit}`;
    return t;
  }
  /* The display value of parameter p in the current design (SI values of the last answer). */
  function designValue(p) {
    const d = ctba.channels.fast && ctba.channels.fast.res && ctba.channels.fast.res.design;
    const si = d && p.name in d.values ? d.values[p.name] : p.value;
    return typeof si === 'number' ? si * p.display_per_si : NaN;
  }

  /* ---- the parameter column ------------------------------------------------------------- */

  function buildParams() {
    const aside = $('#params');
    aside.textContent = '';
    for (const sec of ctba.catalogue.sections) {
      const ps = ctba.catalogue.params.filter((p) => p.section === sec);
      const det = el('details', { open: ps.some((p) => p.slider) }, el('summary', { text: sec }));
      for (const p of ps) det.append(paramRow(p));
      aside.append(det);
    }
  }

  function paramRow(p) {
    const num = el('input', { class: 'num', type: 'text', 'data-param': p.name, spellcheck: false, placeholder: p.optional ? 'not set' : '' });
    num.setAttribute('aria-label', `${p.name} [${p.display_unit}]`);
    const row = el('div', { class: 'param', 'data-name': p.name, title: `${p.meaning} (${p.source})` },
      el('div', { class: 'name' }, el('b', { text: p.symbol }), ' ', el('span', { text: p.meaning })),
      el('div', { class: 'numbox' }, num, el('span', { class: 'unit', text: unitText(p.display_unit) })));
    if (p.slider) {
      const sl = el('input', { type: 'range', min: 0, max: 1000, step: 1, 'data-param': p.name });
      sl.setAttribute('aria-label', `${p.name} slider`);
      sl.addEventListener('input', () => {
        const v = Number(sliderValue(p.slider, Number(sl.value)).toPrecision(4));
        num.value = String(v);
        setOverride(p, overrideText(p, String(v)));
      });
      row.append(sl);
    }
    num.addEventListener('change', () => {
      const t = num.value.trim();
      if (!t) delete ctba.overrides[p.name];
      else setOverride(p, overrideText(p, t), true);
      if (!t) changed();
    });
    return row;
  }

  function setOverride(p, text, fromField) {
    ctba.overrides[p.name] = text;
    if (fromField) {
      const sl = document.querySelector(`input[type=range][data-param="${p.name}"]`);
      const v = parseFloat(text);
      if (sl && Number.isFinite(v) && text.trim().endsWith(p.display_unit)) sl.value = sliderPos(p.slider, v);
    }
    changed();
  }

  /* Show the design: overrides as typed, the rest from the last answer. */
  function syncParams() {
    const d = ctba.channels.fast && ctba.channels.fast.res && ctba.channels.fast.res.design;
    for (const p of ctba.catalogue.params) {
      const row = document.querySelector(`.param[data-name="${p.name}"]`);
      const num = row.querySelector('input.num'), sl = row.querySelector('input[type=range]');
      const o = ctba.overrides[p.name];
      row.classList.toggle('changed', o !== undefined);
      row.classList.toggle('derived', !!(d && !(p.name in d.given) && o === undefined && p.derived));
      if (document.activeElement === num) continue;
      let v;
      if (o !== undefined) {
        const s = String(o);
        num.value = typeof o === 'number' ? fmt(o * p.display_per_si) : s.endsWith(' ' + p.display_unit) ? s.slice(0, -p.display_unit.length - 1) : s;
        v = typeof o === 'number' ? o * p.display_per_si : parseFloat(num.value);
      } else {
        v = designValue(p);
        num.value = Number.isFinite(v) ? fmt(v) : '';
      }
      if (sl && document.activeElement !== sl && Number.isFinite(v)) sl.value = sliderPos(p.slider, v);
    }
  }

  /* ---- requests ------------------------------------------------------------------------- */

  function designBody() {
    const params = {};
    for (const [k, v] of Object.entries(ctba.overrides)) params[k] = v;
    return params;
  }

  function makeChannel(name, analyses, render) {
    const ch = { name, analyses, render, busy: false, again: false, firstInput: null, res: null, lastMs: null, serverMs: 0 };
    ctba.channels[name] = ch;
    return ch;
  }

  function changed() {
    const t = performance.now();
    for (const ch of Object.values(ctba.channels)) {
      if (ch.firstInput == null) ch.firstInput = t;
      send(ch);
    }
  }

  async function send(ch) {
    if (ch.busy) {
      ch.again = true;
      return;
    }
    ch.busy = true;
    ch.again = false;
    const t0 = ch.firstInput != null ? ch.firstInput : performance.now();
    ch.firstInput = null;
    const body = { params: designBody(), analyses: ch.analyses };
    if (ch.name === 'fast' && ctba.measured) body.measured = { name: ctba.measured.name, text: ctba.measured.text };
    /* the step steer's time histories are many: only the columns on show (all, the first time) */
    if (ch.name === 'slow') body.curves = ctba.stepColumns ? STEP_DEFAULT.map((d, k) => ctba.choice[`step-${k}`] || d) : true;
    ch.lastSent = body;
    try {
      const r = await fetch('/api/run', { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
      var j = await r.json();
    } catch (e) {
      j = { error: `the server did not answer: ${e.message}` };
    }
    if (j.error) {
      setError(ch.name, j.error, j.field);
      if (j.field === 'measured') dropMeasured();
    } else {
      setError(ch.name, null);
      ch.res = j;
      ch.serverMs = j.elapsed_ms || 0;
      ch.render(j);
      ch.lastMs = performance.now() - t0;
      const key = ch.name === 'fast' ? 'kc' : 'step';
      ctba.stats[key].push(ch.lastMs);
      ctba.stats[key + 'Server'].push(ch.serverMs);
    }
    ch.busy = false;
    status();
    if (ch.again) send(ch);
    else if (ctba.idle()) document.body.dataset.state = 'ready';
  }

  ctba.idle = () => Object.values(ctba.channels).every((c) => !c.busy && !c.again);

  /* ---- charts --------------------------------------------------------------------------- */

  /* A chart by id, made again when its series change, else given the new data. */
  function chart(container, id, title, controls, xlabel, ylabel, series, tables, bands) {
    let box = document.getElementById(id);
    if (!box) {
      box = el('div', { class: 'chart', id }, el('div', { class: 'head' }, el('span', { class: 'title' }), el('span', { class: 'ctl' })), el('div', { class: 'plot' }));
      container.append(box);
    }
    const keyText = series.filter((s) => !s.band && !s.dash && !s.points).map((s) => s.label).join(', ') +
      (series.some((s) => s.dash) ? '; dashed: baseline' : '') + (series.some((s) => s.points) ? '; markers: measured' : '') +
      (bands && bands.length ? '; shaded: typical' : '');
    box.querySelector('.title').textContent = `${title} (${keyText})`;
    const ctl = box.querySelector('.ctl');
    if (controls && ctl.firstChild !== controls) ctl.replaceChildren(controls);
    const data = uPlot.join(tables);   /* one ascending abscissa (the brake tests run 0 .. -3 kN) */
    const sig = JSON.stringify([xlabel, ylabel, series.map((s) => [s.label, s.dash, s.points]), bands]);
    let u = ctba.charts[id];
    if (u && u._sig === sig) {
      u.setData(data);
      return u;
    }
    if (u) u.destroy();
    const width = Math.max(300, box.clientWidth - 8);
    const opts = {
      width, height: 230, scales: { x: { time: false } }, legend: { show: false },
      axes: [{ label: xlabel }, { label: ylabel, size: 60 }],
      series: [{ label: xlabel }].concat(series.map((s) => ({
        label: s.label, stroke: s.band ? 'rgba(0,0,0,0)' : s.color, width: s.band ? 1 : 1.6, dash: s.dash ? [6, 4] : undefined,
        spanGaps: true, points: s.points ? { show: true, size: 7, stroke: s.color, fill: '#fff' } : { show: false },
        paths: s.points ? () => null : undefined,
      }))),
      bands: (bands || []).map((b) => ({ series: b, fill: 'rgba(46, 160, 67, 0.16)' })),
    };
    u = new uPlot(opts, data, box.querySelector('.plot'));
    u._sig = sig;
    ctba.charts[id] = u;
    return u;
  }

  /* Curve columns grouped into channels: "toe" for toe_l and toe_r, "roll_angle" alone. */
  function channelsOf(columns) {
    const out = [];
    for (const c of columns.slice(1)) {
      const base = /_[lr]$/.test(c) ? c.slice(0, -2) : c;
      if (!out.includes(base)) out.push(base);
    }
    return out;
  }

  function selector(id, options, current, onchange) {
    let s = document.getElementById(id);
    if (!s) {
      s = el('select', { id });
      s.addEventListener('change', () => onchange(s.value));
    }
    if (s.options.length !== options.length || [...s.options].some((o, i) => o.value !== options[i])) {
      s.replaceChildren(...options.map((o) => el('option', { value: o, text: o })));
    }
    s.value = current;
    return s;
  }

  const col = (t, name) => t.data[t.columns.indexOf(name)];
  const unitOf = (t, name) => t.units[t.columns.indexOf(name)];

  function metricValue(res, key) {
    const list = res && res.kc && res.kc.metric_list;
    const m = list && list.find((x) => x.key === key);
    return m ? m.value : NaN;
  }
  function typicalOf(key) {
    const m = ctba.catalogue.kc_metrics.find((x) => x.key === key);
    return m && m.typical;
  }

  function renderKc(res) {
    const box = $('#kc-charts');
    const base = ctba.baseline && ctba.baseline.fast;
    for (const [test, t] of Object.entries(res.kc.curves || {})) {
      const chans = channelsOf(t.columns);
      const id = `kc-${test}`;
      const ch = ctba.choice[id] || (chans.includes('toe') ? 'toe' : chans[0]);
      const sel = selector(`sel-${id}`, chans, ch, (v) => { ctba.choice[id] = v; renderKc(ctba.channels.fast.res); });
      const names = t.columns.includes(ch) ? [ch] : [ch + '_l', ch + '_r'];
      const x = t.data[0];
      const series = [], tables = [[x]];
      names.forEach((n, i) => { series.push({ label: n, color: COLORS[i] }); tables[0].push(col(t, n)); });
      /* the typical range as a band through the curve's value at zero load */
      const bands = [];
      for (const b of BANDS) {
        const typ = typicalOf(b.metric);
        if (b.test !== test || !typ) continue;
        for (const n of names) {
          if (!(n in b.cols)) continue;
          const y = col(t, n), k = b.cols[n] * b.scale;
          const y0 = interpAt(x, y, 0);
          const lo = x.map((xi) => y0 + Math.min(k * typ[0] * xi, k * typ[1] * xi));
          const hi = x.map((xi) => y0 + Math.max(k * typ[0] * xi, k * typ[1] * xi));
          const i = series.length + 1;
          series.push({ label: `${n} typical`, color: 'rgba(46,160,67,0.5)', band: true }, { label: '', color: 'rgba(46,160,67,0.5)', band: true });
          tables[0].push(hi, lo);
          bands.push([i, i + 1]);
        }
      }
      if (base && base.kc.curves[test]) {
        const bt = base.kc.curves[test], row = [bt.data[0]];
        names.forEach((n, i) => { series.push({ label: `${n} baseline`, color: COLORS[i], dash: true }); row.push(col(bt, n)); });
        tables.push(row);
      }
      const meas = ctba.measured && ctba.measured.points[test];
      if (meas && (ch === 'toe' || ch === 'camber')) {
        names.forEach((n, i) => {
          const pts = meas.filter((p) => Number.isFinite(p[n]));
          if (!pts.length) return;
          series.push({ label: `${n} measured`, color: COLORS[i], points: true });
          tables.push([pts.map((p) => p.input), pts.map((p) => p[n])]);
        });
      }
      const fr = res.kc.fit_ranges[test];
      chart(box, id, `${test.replace('_', ' ')} test`, sel, `${fr.input} [${fr.unit}]`, `${ch} [${unitOf(t, names[0])}]`, series, tables, bands);
    }
    renderComparison(res.kc.comparison);
  }

  function interpAt(x, y, xq) {
    for (let i = 0; i + 1 < x.length; i++) {
      const a = x[i], b = x[i + 1];
      if (xq >= Math.min(a, b) && xq <= Math.max(a, b)) return a === b ? y[i] : y[i] + ((y[i + 1] - y[i]) * (xq - a)) / (b - a);
    }
    return y[Math.abs(x[0]) < Math.abs(x[x.length - 1]) ? 0 : x.length - 1];
  }

  function renderComparison(cmp) {
    const box = $('#comparison');
    box.textContent = '';
    if (!cmp) return;
    const tb = el('tbody');
    for (const [test, curves] of Object.entries(cmp)) {
      if (test === 'file') continue;
      for (const [curve, c] of Object.entries(curves))
        tb.append(el('tr', {}, el('td', { text: test }), el('td', { text: curve }), el('td', { class: 'n', text: String(c.points) }),
          el('td', { class: 'n', text: fmt(c.sim_slope) }), el('td', { class: 'n', text: fmt(c.measured_slope) }),
          el('td', { class: 'n', text: fmt(c.ratio) }), el('td', { text: c.sign_agree ? 'same sign' : 'SIGN DIFFERS' }),
          el('td', { class: 'n', text: fmt(c.rms_deg) }), el('td', { text: c.slope_unit })));
    }
    box.append(el('h2', {}, 'Measured ', el('small', { text: `(${cmp.file})` })),
      el('table', {}, el('thead', {}, el('tr', {}, ...['test', 'curve', 'points', 'sim slope', 'measured slope', 'ratio', 'sign', 'RMS [deg]', 'unit'].map((h) => el('th', { text: h })))), tb));
  }

  function renderStep(res) {
    const s = res.step_steer, t = s.curves, box = $('#step-charts');
    if (!t) return;
    if (!ctba.stepColumns) ctba.stepColumns = t.columns.slice(1);
    const base = ctba.baseline && ctba.baseline.slow && ctba.baseline.slow.step_steer.curves;
    const cols = ctba.stepColumns;
    STEP_DEFAULT.forEach((def, k) => {
      const id = `step-${k}`;
      const ch = ctba.choice[id] || def;
      const sel = selector(`sel-${id}`, cols, ch, (v) => { ctba.choice[id] = v; send(ctba.channels.slow); });
      if (!t.columns.includes(ch)) return;   /* asked for, on its way */
      const series = [{ label: ch, color: COLORS[k % COLORS.length] }], tables = [[t.data[0], col(t, ch)]];
      if (base && base.columns.includes(ch)) {
        series.push({ label: `${ch} baseline`, color: COLORS[k % COLORS.length], dash: true });
        tables.push([base.data[0], col(base, ch)]);
      }
      chart(box, id, ch.replace(/_/g, ' '), sel, 'time [s]', `${ch} [${unitOf(t, ch)}]`, series, tables, []);
    });
    $('#step-note').textContent = `(${fmt(s.speed_kph)} km/h, ${fmt(s.steer_deg)} deg, ramp ${fmt(s.ramp_s)} s; ISO 7401 metrics in the table)`;
  }

  /* ---- tables --------------------------------------------------------------------------- */

  function metricRows() {
    const rows = [], add = (group, list, baseList) => {
      for (const m of list || []) rows.push({ group, m, b: baseList && baseList.find((x) => x.key === m.key) });
    };
    const f = ctba.channels.fast.res, s = ctba.channels.slow.res, B = ctba.baseline;
    if (f && f.kc) add('kc', f.kc.metric_list, B && B.fast && B.fast.kc.metric_list);
    if (s && s.step_steer) add('step steer (ISO 7401)', s.step_steer.metric_list, B && B.slow && B.slow.step_steer.metric_list);
    return rows;
  }

  function renderMetrics() {
    const tb = $('#metrics tbody');
    tb.textContent = '';
    let last = null;
    for (const { group, m, b } of metricRows()) {
      const g = group === 'kc' ? m.key.split('.')[0].replace('_', ' ') + ' test' : group;
      if (g !== last) tb.append(el('tr', { class: 'group' }, el('td', { colSpan: 6, text: g })));
      last = g;
      const out = m.typical && Number.isFinite(m.value) && (m.value < m.typical[0] || m.value > m.typical[1]);
      const d = b ? m.value - b.value : NaN;
      const pct = b && b.value ? (100 * d) / Math.abs(b.value) : NaN;
      tb.append(el('tr', { 'data-key': m.key },
        el('td', { text: m.label }),
        el('td', { class: 'n value' + (out ? ' out' : ''), text: fmt(m.value), 'data-value': String(m.value) }),
        el('td', { text: m.unit }),
        el('td', { class: 'n ab base', text: b ? fmt(b.value) : '\u2013', 'data-value': b ? String(b.value) : '' }),
        el('td', { class: 'n ab delta' + (d > 0 ? ' up' : d < 0 ? ' down' : ''), 'data-value': String(d),
          text: b ? `${fmtDelta(d)}${Number.isFinite(pct) && d ? ` (${fmtDelta(pct)} %)` : ''}` : '\u2013' }),
        el('td', { text: m.typical ? `${fmt(m.typical[0])} .. ${fmt(m.typical[1])}` : '' })));
    }
  }

  function renderModes(res) {
    const tb = $('#modes tbody'), md = (res.modes && res.modes.modes) || [];
    const B = ctba.baseline && ctba.baseline.fast && ctba.baseline.fast.modes.modes;
    tb.textContent = '';
    const seen = {}, bseen = {};
    const bkey = (B || []).filter((m) => !m.name.startsWith('static:')).map((m) => { bseen[m.name] = (bseen[m.name] || 0) + 1; return [m.name + '#' + bseen[m.name], m]; });
    const bmap = Object.fromEntries(bkey);
    let nstatic = 0;
    for (const m of md) {
      if (m.name.startsWith('static:')) { nstatic++; continue; }
      seen[m.name] = (seen[m.name] || 0) + 1;
      const b = bmap[m.name + '#' + seen[m.name]];
      const osc = m.freq_hz > 0;
      tb.append(el('tr', {}, el('td', { text: m.name }),
        el('td', { class: 'n', text: osc ? fmt(m.freq_hz) : `${fmt(m.re)} 1/s` }),
        el('td', { class: 'n', text: osc ? m.damping_ratio.toFixed(3) : '\u2013' }),
        el('td', { class: 'n ab', text: b ? (b.freq_hz > 0 ? fmt(b.freq_hz) : `${fmt(b.re)} 1/s`) : '\u2013' }),
        el('td', { class: 'n ab', text: b && osc && b.freq_hz > 0 ? fmtDelta(m.freq_hz - b.freq_hz) : '\u2013' })));
    }
    $('#modes-note').textContent = `(straight running at ${fmt(res.modes.speed_kph)} km/h; ${nstatic} zero eigenvalues not listed)`;
  }

  /* Every "warnings" list anywhere in the answers. */
  function renderWarnings() {
    const texts = new Set();
    const walk = (o) => {
      if (!o || typeof o !== 'object') return;
      for (const [k, v] of Object.entries(o)) {
        if (k === 'warnings' && Array.isArray(v))
          for (const w of v) texts.add(typeof w === 'string' ? w : `${w.analysis ? w.analysis + ': ' : ''}${w.text || w.message || JSON.stringify(w)}`);
        else if (k !== 'curves' && typeof v === 'object') walk(v);
      }
    };
    walk(ctba.channels.fast.res);
    walk(ctba.channels.slow.res);
    $('#warnings').replaceChildren(...[...texts].map((t) => el('li', { text: t })));
  }

  function renderFast(res) {
    syncParams();
    renderKc(res);
    renderModes(res);
    renderMetrics();
    renderWarnings();
    document.body.dataset.kcRenders = String(++ctba.renders.kc);
  }
  function renderSlow(res) {
    renderStep(res);
    renderMetrics();
    renderWarnings();
    document.body.dataset.stepRenders = String(++ctba.renders.step);
  }

  /* ---- baseline, files ------------------------------------------------------------------ */

  function setBaseline(b) {
    ctba.baseline = b;
    document.body.classList.toggle('has-baseline', !!b);
    $('#unpin').disabled = $('#to-baseline').disabled = !b;
    $('#ab-note').textContent = b ? '(change: this design minus the pinned baseline)' : '';
    if (ctba.channels.fast.res) renderFast(ctba.channels.fast.res);
    if (ctba.channels.slow.res) renderSlow(ctba.channels.slow.res);
  }

  function readFile(input, fn) {
    const f = input.files && input.files[0];
    if (!f) return;
    f.text().then((text) => fn(f.name, text));
    input.value = '';
  }

  async function loadParams(name, text) {
    const r = await fetch('/api/params/read', { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ file: { name, text } }) });
    const j = await r.json();
    if (!r.ok) return setError('file', j.error || `HTTP ${r.status}`, j.field);
    setError('file', null);
    ctba.overrides = {};
    for (const [k, v] of Object.entries(j.design.given)) ctba.overrides[k] = v;
    changed();
  }

  /* Measured K&C curves (docs/kc.md): the server checks the file; here only the points. */
  function setMeasured(name, text) {
    const points = {};
    let header = null;
    for (const line of text.split(/\r?\n/)) {
      const s = line.trim();
      if (!s || s.startsWith('#')) continue;
      const c = s.split(',').map((x) => x.trim());
      if (!header) { header = c; continue; }
      const test = c[0].replace('-', '_'), p = { input: parseFloat(c[1]) };
      ['toe_l', 'toe_r', 'camber_l', 'camber_r'].forEach((k, i) => { p[k] = c[i + 2] === '' ? NaN : parseFloat(c[i + 2]); });
      (points[test] = points[test] || []).push(p);
    }
    ctba.measured = { name, text, points };
    $('#unmeasure').hidden = false;
    changed();
  }
  function dropMeasured() {
    ctba.measured = null;
    $('#unmeasure').hidden = true;
  }

  async function download() {
    const r = await fetch('/api/params/file', { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ params: designBody() }) });
    if (!r.ok) return setError('download', (await r.json()).error);
    const url = URL.createObjectURL(await r.blob());
    const a = el('a', { href: url, download: 'ctba-params.txt' });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 1000);
  }

  async function graphs() {
    const r = await fetch('/api/graph');
    const j = await r.json();
    const sel = $('#graph-select');
    sel.replaceChildren(...j.graphs.map((g) => el('option', { value: g, text: g })));
    const show = () => {
      const img = el('img', { src: `/api/graph/${sel.value}.svg`, alt: `bond graph ${sel.value}` });
      img.addEventListener('error', async () => {
        const e = await fetch(img.src).then((x) => x.json()).catch(() => ({ error: 'cannot draw the bond graph' }));
        $('#graph').textContent = e.error;
      });
      $('#graph').replaceChildren(img);
    };
    $('#graph-show').addEventListener('click', show);
    sel.addEventListener('change', show);
  }

  /* ---- start ---------------------------------------------------------------------------- */

  async function start() {
    makeChannel('fast', ['kc', 'modes'], renderFast);
    makeChannel('slow', ['step-steer'], renderSlow);
    const r = await fetch('/api/params');
    ctba.catalogue = await r.json();
    for (const p of ctba.catalogue.params) ctba.info[p.name] = p;
    buildParams();
    $('#pin').addEventListener('click', () => setBaseline({ overrides: { ...ctba.overrides }, fast: ctba.channels.fast.res, slow: ctba.channels.slow.res }));
    $('#unpin').addEventListener('click', () => setBaseline(null));
    $('#to-baseline').addEventListener('click', () => { ctba.overrides = { ...ctba.baseline.overrides }; changed(); });
    $('#reset').addEventListener('click', () => { ctba.overrides = {}; changed(); });
    $('#param-file').addEventListener('change', (e) => readFile(e.target, loadParams));
    $('#measured-file').addEventListener('change', (e) => readFile(e.target, setMeasured));
    $('#unmeasure').addEventListener('click', () => { dropMeasured(); changed(); });
    $('#download').addEventListener('click', download);
    document.addEventListener('dragover', (e) => { e.preventDefault(); document.body.classList.add('dragging'); });
    document.addEventListener('dragleave', () => document.body.classList.remove('dragging'));
    document.addEventListener('drop', (e) => {
      e.preventDefault();
      document.body.classList.remove('dragging');
      const f = e.dataTransfer.files[0];
      if (f) f.text().then((t) => (/\.csv$/i.test(f.name) ? setMeasured : loadParams)(f.name, t));
    });
    window.addEventListener('resize', () => {
      for (const [id, u] of Object.entries(ctba.charts)) u.setSize({ width: Math.max(300, document.getElementById(id).clientWidth - 8), height: 230 });
    });
    graphs();
    changed();
  }
  start().catch((e) => setError('start', `cannot start the page: ${e.message}`));
})();
