/*
 * serve_page.js -- from slider input to redrawn curves, in the browser.
 *
 * Starts `ctba serve --port 0`, opens the page in Debian's headless Chromium (Playwright), and
 * moves the k_ty slider N times with the keyboard (one arrow key press, then the next when the
 * K&C curves are redrawn).  The page itself measures, with performance.now(), the time from the
 * input event to the end of the redraw of the K&C charts and the tables (ctba.stats.kc), and the
 * same for the step steer (ctba.stats.step); printed here as median, 95th percentile and maximum.
 * The step steer is computed at the same time on the server, as when a person drags the slider.
 *
 * Usage: node bench/serve_page.js CTBA_EXE NODE_MODULES_DIR [N]   (N = 60)
 */
'use strict';

const { spawn } = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');

const [ctbaExe, nodeModules, nArg] = process.argv.slice(2);
const { chromium } = require(path.resolve(nodeModules, 'playwright-core'));
const N = Number(nArg) || 60;

function startServer() {
  return new Promise((resolve, reject) => {
    const p = spawn(ctbaExe, ['serve', '--port', '0', '--quiet'], { stdio: ['ignore', 'pipe', 'inherit'] });
    let buf = '';
    p.stdout.on('data', (d) => {
      buf += d;
      const m = /http:\/\/127\.0\.0\.1:\d+\//.exec(buf);
      if (m) resolve({ proc: p, url: m[0] });
    });
    p.on('exit', (code) => reject(new Error(`ctba serve exited with ${code}`)));
  });
}

const summary = (v) => {
  const s = [...v].sort((a, b) => a - b);
  const q = (p) => s[Math.min(s.length - 1, Math.round(p * (s.length - 1)))];
  return `median ${q(0.5).toFixed(1)} ms, p95 ${q(0.95).toFixed(1)} ms, max ${s[s.length - 1].toFixed(1)} ms (${s.length} redraws)`;
};

(async () => {
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'ctba-bench-'));
  const server = await startServer();
  const browser = await chromium.launchPersistentContext(tmp, {
    executablePath: '/usr/bin/chromium', headless: true, viewport: { width: 1400, height: 1000 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  try {
    const page = await browser.newPage();
    await page.goto(server.url);
    await page.waitForFunction(() => window.ctba && window.ctba.idle() && window.ctba.renders.kc > 0 && window.ctba.renders.step > 0);
    await page.evaluate(() => { for (const k of Object.keys(window.ctba.stats)) window.ctba.stats[k] = []; });
    const slider = page.locator('input[type=range][data-param="k_ty"]');
    await slider.focus();
    for (let i = 0; i < N; i++) {
      const n = await page.evaluate(() => window.ctba.renders.kc);
      await slider.press(i % 20 < 10 ? 'ArrowRight' : 'ArrowLeft');
      await page.waitForFunction((k) => window.ctba.renders.kc > k && !window.ctba.channels.fast.busy, n);
    }
    await page.waitForFunction(() => window.ctba.idle());
    const st = await page.evaluate(() => window.ctba.stats);
    console.log(`slider input to redrawn K&C curves and tables:  ${summary(st.kc)}`);
    console.log(`slider input to redrawn step-steer curves:      ${summary(st.step)}`);
    console.log(`  of which in the server (K&C + modes):         ${summary(st.kcServer)}`);
    console.log(`  the rest (transfer, parse, redraw), K&C:      ${summary(st.kc.map((v, i) => v - st.kcServer[i]))}`);
  } finally {
    await browser.close();
    server.proc.removeAllListeners('exit');
    server.proc.kill('SIGTERM');
    fs.rmSync(tmp, { recursive: true, force: true });
  }
})().catch((e) => {
  console.error(e);
  process.exit(1);
});
