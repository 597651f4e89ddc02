/*
 * browser_serve.js -- the design page in a real browser: Debian's headless Chromium driven by
 * Playwright (playwright-core from the build's npm install), against `ctba serve` on a free port.
 *
 * What a user does, checked against the command line: move the k_ty slider with the keyboard
 * and the roll steer in the metric table and the roll steer of the plotted toe curves (a
 * least-squares fit done here, on the points the chart draws) equal what `ctba kc --set
 * k_ty=... --json` gives for the value the page sent; pin a baseline, move again, and the
 * change column equals the difference of the two command-line answers; load a parameter file
 * and the page shows its design and the command's answer for `--params FILE`; type a bad value
 * and the page shows the server's message and marks the field.  Every request the page makes
 * goes to the server itself (the page works without a network).  No timing is checked.
 *
 * Usage: node tests/browser_serve.js CTBA_EXE NODE_MODULES_DIR
 */
'use strict';

const { spawn, execFileSync } = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');

const [ctbaExe, nodeModules] = process.argv.slice(2);
const { chromium } = require(path.resolve(nodeModules, 'playwright-core'));

/* Server and command line compute each equilibrium to the solver's tolerance (1e-9 residual) on
 * compositions compiled once or afresh: they agree to round-off, far inside 1e-9 relative. */
const RTOL = 1e-9;

let failures = 0, passes = 0;
function check(ok, what) {
  if (ok) passes++;
  else {
    failures++;
    console.error(`FAIL: ${what}`);
  }
}
const close = (a, b, tol = RTOL) => Math.abs(a - b) <= tol * Math.max(Math.abs(a), Math.abs(b)) + 1e-12;

function cli(args, tmp) {
  const out = execFileSync(ctbaExe, [...args, '--json', '--out', path.join(tmp, 'cli')], { encoding: 'utf8' });
  return JSON.parse(out);
}

function startServer() {
  return new Promise((resolve, reject) => {
    const p = spawn(ctbaExe, ['serve', '--port', '0', '--threads', '2', '--quiet'], { stdio: ['ignore', 'pipe', 'inherit'] });
    let buf = '';
    p.stdout.on('data', (d) => {
      buf += d;
      const m = /http:\/\/127\.0\.0\.1:\d+\//.exec(buf);
      if (m) resolve({ proc: p, url: m[0] });
    });
    p.on('exit', (code) => reject(new Error(`ctba serve exited with ${code}`)));
  });
}

/* Least-squares slope of y over x, the points where both are numbers (as docs/kc.md fits). */
function slope(x, y) {
  const xs = [], ys = [];
  for (let i = 0; i < x.length; i++) if (Number.isFinite(x[i]) && Number.isFinite(y[i])) xs.push(x[i]), ys.push(y[i]);
  const mx = xs.reduce((a, b) => a + b, 0) / xs.length, my = ys.reduce((a, b) => a + b, 0) / ys.length;
  let sxx = 0, sxy = 0;
  for (let i = 0; i < xs.length; i++) sxx += (xs[i] - mx) ** 2, sxy += (xs[i] - mx) * (ys[i] - my);
  return sxy / sxx;
}

async function main() {
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'ctba-browser-'));
  const server = await startServer();
  const profile = path.join(tmp, 'profile');
  fs.mkdirSync(profile);
  const browser = await chromium.launchPersistentContext(profile, {
    executablePath: '/usr/bin/chromium', headless: true, viewport: { width: 1400, height: 1000 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  try {
    const page = await browser.newPage();
    const foreign = [], pageErrors = [];
    page.on('request', (r) => { if (!r.url().startsWith(server.url) && !r.url().startsWith('data:') && !r.url().startsWith('blob:')) foreign.push(r.url()); });
    page.on('pageerror', (e) => pageErrors.push(e.message));
    await page.goto(server.url);
    const idleAfter = (n) => page.waitForFunction((k) => window.ctba && window.ctba.idle() && window.ctba.renders.kc > k && window.ctba.renders.step > 0, n, { timeout: 60000 });
    await idleAfter(0);
    const renders = () => page.evaluate(() => window.ctba.renders.kc);
    const metric = (key) => page.evaluate((k) => {
      const td = document.querySelector(`tr[data-key="${k}"] td.value`);
      const tr = td && td.parentElement;
      return td && { value: Number(td.dataset.value), text: td.textContent, base: tr.querySelector('td.base').dataset.value, delta: Number(tr.querySelector('td.delta').dataset.value) };
    }, key);
    const plottedRollSteer = () => page.evaluate(() => {
      const u = window.ctba.charts['kc-roll'];
      const idx = (label) => u.series.findIndex((s) => s.label === label);
      return { x: u.data[0], l: u.data[idx('toe_l')], r: u.data[idx('toe_r')], labels: u.series.map((s) => s.label) };
    });
    const sentKty = () => page.evaluate(() => window.ctba.channels.fast.lastSent.params.k_ty);
    const KEY = 'roll.roll_steer_deg_per_deg';

    /* the default design, as the command computes it */
    const cli0 = cli(['kc'], tmp).roll.roll_steer_deg_per_deg;
    const m0 = await metric(KEY);
    check(m0 && close(m0.value, cli0), `default roll steer ${m0 && m0.value} vs ctba kc ${cli0}`);

    /* move the k_ty slider: three PageUp presses, each an input event */
    let n = await renders();
    const slider = page.locator('input[type=range][data-param="k_ty"]');
    await slider.focus();
    for (let i = 0; i < 3; i++) await slider.press('PageUp');
    await idleAfter(n);
    const k1 = await sentKty();
    const shown1 = await page.inputValue('input.num[data-param="k_ty"]');
    check(k1 === `${shown1} N m/deg`, `the page sent k_ty '${k1}', its field shows '${shown1}' N m/deg`);
    const cli1 = cli(['kc', '--set', `k_ty=${k1}`], tmp).roll.roll_steer_deg_per_deg;
    const m1 = await metric(KEY);
    check(close(m1.value, cli1), `roll steer in the table ${m1.value} vs ctba kc --set k_ty=${k1}: ${cli1}`);
    check(m1.text === String(Number(cli1.toPrecision(4))), `roll steer shown '${m1.text}' vs ${cli1}`);
    check(Math.abs(m1.value - m0.value) > 1e-3 * Math.abs(m0.value), `the slider changed the roll steer (${m0.value} -> ${m1.value})`);
    const p1 = await plottedRollSteer();
    const plotted1 = 0.5 * (slope(p1.x, p1.r) - slope(p1.x, p1.l));
    check(close(plotted1, cli1), `roll steer of the plotted curves ${plotted1} vs ctba kc ${cli1}`);

    /* pin the baseline, move again: the change column is the difference of two CLI answers */
    await page.click('#pin');
    n = await renders();
    await slider.focus();
    for (let i = 0; i < 2; i++) await slider.press('PageDown');
    await idleAfter(n);
    const k2 = await sentKty();
    const cli2 = cli(['kc', '--set', `k_ty=${k2}`], tmp).roll.roll_steer_deg_per_deg;
    const m2 = await metric(KEY);
    check(close(m2.value, cli2), `roll steer after the pin ${m2.value} vs ctba kc --set k_ty=${k2}: ${cli2}`);
    check(close(Number(m2.base), cli1), `baseline column ${m2.base} vs ${cli1}`);
    check(Math.abs(m2.delta - (cli2 - cli1)) <= RTOL * (Math.abs(cli1) + Math.abs(cli2)), `change column ${m2.delta} vs ${cli2 - cli1}`);
    const p2 = await plottedRollSteer();
    check(p2.labels.includes('toe_r baseline'), `the baseline curves are drawn (${p2.labels.join(', ')})`);

    /* load a parameter file */
    const file = path.join(tmp, 'design-b.params');
    fs.writeFileSync(file, '# design B\nk_ty = 3000 N m/deg\nEI_s = 50 kN m^2\n');
    n = await renders();
    await page.setInputFiles('#param-file', file);
    await idleAfter(n);
    const cliB = cli(['kc', '--params', file], tmp).roll.roll_steer_deg_per_deg;
    const mB = await metric(KEY);
    check(close(mB.value, cliB), `roll steer of the loaded file ${mB.value} vs ctba kc --params: ${cliB}`);
    const shownK = await page.inputValue('input.num[data-param="k_ty"]'), shownE = await page.inputValue('input.num[data-param="EI_s"]');
    check(shownK === '3000' && shownE === '50', `the fields show the file's design (k_ty ${shownK}, EI_s ${shownE})`);

    /* measured data: markers on the roll chart, the comparison table under the charts */
    const meas = path.join(tmp, 'rig.csv');
    fs.writeFileSync(meas, 'test,input,toe_l_deg,toe_r_deg,camber_l_deg,camber_r_deg\nroll,-2,0.09,-0.09,,\nroll,2,-0.09,0.09,,\n');
    n = await renders();
    await page.setInputFiles('#measured-file', meas);
    await idleAfter(n);
    const labels = (await plottedRollSteer()).labels;
    check(labels.includes('toe_r measured'), `measured markers drawn (${labels.join(', ')})`);
    const cmpText = await page.textContent('#comparison');
    check(/rig\.csv/.test(cmpText) && /roll/.test(cmpText), `the comparison with rig.csv is shown ('${cmpText.slice(0, 80)}')`);

    /* the bond graph, drawn by Graphviz through the server */
    await page.click('#graph-show');
    await page.selectOption('#graph-select', 'rig');
    await page.waitForFunction(() => { const i = document.querySelector('#graph img'); return i && /rig\.svg$/.test(i.src) && i.complete && i.naturalWidth > 0; }, null, { timeout: 60000 });
    check(true, 'the bond graph is drawn');

    /* a bad value: the server's message, the field marked, the last good answer kept */
    await page.fill('input.num[data-param="k_ty"]', '-5');
    await page.press('input.num[data-param="k_ty"]', 'Enter');
    await page.waitForFunction(() => !document.querySelector('#error').hidden && window.ctba.idle(), null, { timeout: 60000 });
    const errText = await page.textContent('#error');
    check(/params\.k_ty: k_ty must be positive/.test(errText), `error shown: '${errText}'`);
    check(await page.evaluate(() => document.querySelector('.param[data-name="k_ty"]').classList.contains('bad')), 'the k_ty field is marked');
    const mBad = await metric(KEY);
    check(close(mBad.value, cliB), 'the results stay those of the last good design');

    check(foreign.length === 0, `every request goes to the server (others: ${foreign.join(', ')})`);
    check(pageErrors.length === 0, `no script error on the page (${pageErrors.join('; ')})`);
  } finally {
    await browser.close();
    server.proc.removeAllListeners('exit');
    const exited = new Promise((r) => server.proc.on('exit', (code) => r(code)));
    server.proc.kill('SIGTERM');
    check((await exited) === 0, 'the server stops cleanly on SIGTERM');
    fs.rmSync(tmp, { recursive: true, force: true });
  }
  console.log(`${passes} passed, ${failures} failed`);
  process.exit(failures ? 1 : 0);
}

main().catch((e) => {
  console.error(e);
  process.exit(1);
});
