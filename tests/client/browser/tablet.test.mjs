// The tablet page in a real browser: Debian's chromium, headless, driven by playwright-core.
//   node tablet.test.mjs URL SCREENSHOT_DIR
// URL is a running reacq-tablet whose camera a streamer feeds with real frames (see
// tests/client/browser_test.sh, which starts the server, the streamer and the gateway).
//
// Checks, in order (each failure ends the test with a message and exit status 1):
//  1. the page shows the camera's live frames (the canvas is drawn from the Watch stream);
//  2. a lasso drawn with real touch pointer events freezes the frame on screen, and the name
//     typed + Teach creates the object: success feedback, and the object in the list;
//  3. on a later frame the detection of that object is drawn: its outline in its colour on the
//     canvas pixels, and its label; a screenshot is saved;
//  4. errors of the server are shown clearly: a duplicate name (ALREADY_EXISTS, lasso drawn with
//     the mouse) and a lasso with too few keypoints inside (FAILED_PRECONDITION);
//  5. rename and delete from the list.
import { chromium } from 'playwright-core';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const [url, shotDir] = process.argv.slice(2);
if (!url || !shotDir) {
  console.error('usage: node tablet.test.mjs URL SCREENSHOT_DIR');
  process.exit(2);
}
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
const NAME = 'graffiti wall';
const checks = [];
const pass = (what) => { checks.push(what); console.log(`ok ${checks.length} - ${what}`); };

function fail(message) {
  console.error(`FAIL: ${message}`);
  throw new Error(message);
}

// An ellipse around the centre of the image, in image px; `overshoot` > 1 runs past the start
// as a hurried finger does (the loop then crosses itself, and the page keeps the closed loop).
function ellipse(w, h, fx, fy, overshoot = 1, n = 48) {
  const pts = [];
  for (let k = 0; k <= Math.round(n * overshoot); k++) {
    const t = (2 * Math.PI * k) / n;
    const shrink = k > n ? 1 - (0.04 * (k - n)) / (n * (overshoot - 1)) : 1;  // drifts inwards
    pts.push([w / 2 + shrink * (fx * w / 2) * Math.cos(t), h / 2 + shrink * (fy * h / 2) * Math.sin(t)]);
  }
  return pts;
}

async function canvasGeometry(page) {
  return page.evaluate(() => {
    const c = document.getElementById('view');
    const r = c.getBoundingClientRect();
    return { x: r.left, y: r.top, w: r.width, h: r.height, cw: c.width, ch: c.height };
  });
}

const toClient = (g, [x, y]) => [g.x + (x * g.w) / g.cw, g.y + (y * g.h) / g.ch];

async function drawWithMouse(page, points) {
  const g = await canvasGeometry(page);
  const client = points.map((p) => toClient(g, p));
  await page.mouse.move(...client[0]);
  await page.mouse.down();
  for (const p of client.slice(1)) await page.mouse.move(p[0], p[1], { steps: 2 });
  await page.mouse.up();
}

// Real touch input through the DevTools protocol: the page sees pointer events of type "touch".
async function drawWithTouch(page, cdp, points) {
  const g = await canvasGeometry(page);
  const client = points.map((p) => toClient(g, p));
  const touch = (type, p) => cdp.send('Input.dispatchTouchEvent', {
    type, touchPoints: p ? [{ x: p[0], y: p[1], id: 1, radiusX: 4, radiusY: 4, force: 0.5 }] : [] });
  await touch('touchStart', client[0]);
  for (const p of client.slice(1)) await touch('touchMove', p);
  await touch('touchEnd', null);
}

async function feedback(page) {
  return page.evaluate(() => {
    const f = document.getElementById('feedback');
    return { kind: f.className, text: f.textContent };
  });
}

async function waitForFeedback(page, kind, timeoutMs = 30000) {
  await page.waitForFunction((k) => document.getElementById('feedback').className === k, kind,
                             { timeout: timeoutMs }).catch(async () => {
    const f = await feedback(page);
    fail(`expected ${kind} feedback, got ${f.kind || 'neutral'}: "${f.text}"`);
  });
  return feedback(page);
}

async function main() {
  fs.mkdirSync(shotDir, { recursive: true });
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'reacq-chromium-'));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath,
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
           '--disable-background-networking', '--disable-component-update', '--disable-sync'],
    viewport: { width: 1280, height: 900 },
    hasTouch: true,
  });
  const page = context.pages()[0] || (await context.newPage());
  const consoleErrors = [];
  // HTTP errors of the API are expected (the error cases below); the browser logs each one.
  page.on('console', (m) => {
    if (m.type() === 'error' && !m.text().startsWith('Failed to load resource')) consoleErrors.push(m.text());
  });
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  try {
    await page.goto(url);

    // 1. live frames
    await page.waitForFunction(() => window.reacq && window.reacq.shown && window.reacq.drawnFrames > 0,
                               null, { timeout: 60000 }).catch(() => fail('no camera frame drawn within 60 s'));
    const firstFrame = await page.evaluate(() => window.reacq.shown.frame_id);
    await page.waitForFunction((f) => window.reacq.shown.frame_id > f, firstFrame, { timeout: 30000 })
      .catch(() => fail('the frame on screen does not change: no live stream'));
    const size = await page.evaluate(() => [window.reacq.shown.width, window.reacq.shown.height]);
    pass(`live frames from the Watch stream are drawn (${size[0]}x${size[1]}, frame ${firstFrame} then newer)`);

    // 2. teach by touch
    const cdp = await context.newCDPSession(page);
    const lasso = ellipse(size[0], size[1], 0.5, 0.5);
    await drawWithTouch(page, cdp, ellipse(size[0], size[1], 0.5, 0.5, 1.12));
    const drawn = await page.evaluate(() => ({ n: window.reacq.lasso.length,
                                              frozen: window.reacq.frozen && window.reacq.frozen.frame_id }));
    if (drawn.n < 8 || !drawn.frozen) fail(`touch lasso not recorded (points ${drawn.n}, frozen ${drawn.frozen})`);
    // The display stays on the frame being gestured on while new frames arrive.
    await page.waitForTimeout(1200);
    const stillFrozen = await page.evaluate(() => window.reacq.frozen && window.reacq.frozen.frame_id);
    if (stillFrozen !== drawn.frozen) fail('the frame under the lasso changed while drawing');
    pass(`a lasso drawn by touch pointer events (overshooting its start) is kept as a closed loop of ${drawn.n} points and freezes frame ${drawn.frozen}`);
    await page.fill('#name', NAME);
    await page.click('#teach');
    const taught = await waitForFeedback(page, 'ok');
    if (!taught.text.includes(NAME)) fail(`teach feedback does not name the object: "${taught.text}"`);
    const taughtFrame = await page.evaluate(() => window.reacq.taught[0].frame_id);
    pass(`teach succeeded on the frame on screen (${taughtFrame}): "${taught.text}"`);
    await page.waitForSelector(`#objects li[data-name="${NAME}"]`, { timeout: 10000 })
      .catch(() => fail(`"${NAME}" is not in the object list`));
    pass(`"${NAME}" appears in the object list`);

    // 3. its detection drawn on a later frame
    await page.waitForFunction(([f, name]) => {
      const d = window.reacq.lastDrawn;
      return d && d.frame_id > f && d.detections.some((x) => x.name === name);
    }, [taughtFrame, NAME], { timeout: 60000 })
      .catch(() => fail(`no detection of "${NAME}" drawn on a frame after ${taughtFrame} within 60 s`));
    const evidence = await page.evaluate((name) => {
      const d = window.reacq.lastDrawn;
      const det = d.detections.find((x) => x.name === name);
      const c = document.getElementById('view');
      const g = c.getContext('2d');
      const m = det.color.match(/\d+/g).map(Number);
      let hits = 0, samples = 0;
      const poly = det.polygon;
      for (let k = 0; k < poly.length; k++) {
        const [x1, y1] = poly[k], [x2, y2] = poly[(k + 1) % poly.length];
        for (let t = 0.1; t < 1; t += 0.2) {
          const x = Math.round(x1 + t * (x2 - x1)), y = Math.round(y1 + t * (y2 - y1));
          if (x < 1 || y < 1 || x >= c.width - 1 || y >= c.height - 1) continue;
          samples++;
          const px = g.getImageData(x - 1, y - 1, 3, 3).data;
          let best = 1e9;
          for (let i = 0; i < px.length; i += 4) {
            best = Math.min(best, Math.abs(px[i] - m[0]) + Math.abs(px[i + 1] - m[1]) + Math.abs(px[i + 2] - m[2]));
          }
          if (best < 40) hits++;
        }
      }
      return { frame: d.frame_id, hits, samples, color: det.color, polygon: poly.length };
    }, NAME);
    if (evidence.samples === 0 || evidence.hits < 0.8 * evidence.samples) {
      fail(`the outline of "${NAME}" is not on the canvas: ${evidence.hits}/${evidence.samples} edge samples in ${evidence.color}`);
    }
    pass(`its detection is drawn on later frame ${evidence.frame}: ${evidence.hits}/${evidence.samples} edge samples in ${evidence.color}`);
    const shot = path.join(shotDir, 'tablet-detection.png');
    await page.screenshot({ path: shot, fullPage: true });
    console.log(`screenshot: ${shot}`);

    // 4. server errors shown clearly
    await drawWithMouse(page, lasso);
    await page.fill('#name', NAME.toUpperCase());
    await page.click('#teach');
    const dup = await waitForFeedback(page, 'error');
    if (!dup.text.includes('ALREADY_EXISTS')) fail(`duplicate name: feedback "${dup.text}"`);
    pass(`a duplicate name (mouse lasso) is refused with clear feedback: "${dup.text}"`);
    await page.click('#clear');
    const cx = size[0] * 0.5, cy = size[1] * 0.5;
    await drawWithMouse(page, [[cx, cy], [cx + 6, cy], [cx + 3, cy + 5], [cx, cy]]);
    await page.fill('#name', 'speck');
    await page.click('#teach');
    const tiny = await waitForFeedback(page, 'error');
    if (!tiny.text.includes('FAILED_PRECONDITION') || !/keypoint/.test(tiny.text)) {
      fail(`tiny lasso: feedback "${tiny.text}"`);
    }
    pass(`a lasso too small to teach is refused with clear feedback: "${tiny.text}"`);
    const shotErr = path.join(shotDir, 'tablet-error.png');
    await page.screenshot({ path: shotErr, fullPage: true });
    console.log(`screenshot: ${shotErr}`);
    await page.click('#clear');

    // 5. rename and delete
    await page.click(`#objects li[data-name="${NAME}"] .rename-btn`);
    await page.fill('#objects input.rename', 'left wall');
    await page.click('#objects .save-btn');
    await page.waitForSelector('#objects li[data-name="left wall"]', { timeout: 10000 })
      .catch(() => fail('rename did not show in the list'));
    pass('rename from the list');
    await page.click('#objects li[data-name="left wall"] .delete-btn');
    await page.click('#objects li[data-name="left wall"] .delete-btn');
    await page.waitForFunction(() => !document.querySelector('#objects li[data-name="left wall"]'),
                               null, { timeout: 10000 }).catch(() => fail('delete did not remove it from the list'));
    pass('delete from the list');
    if (consoleErrors.length) fail(`errors in the page console: ${consoleErrors.join(' | ')}`);
    pass('no errors in the page console');
  } catch (e) {
    const shotFail = path.join(shotDir, 'tablet-failure.png');
    await page.screenshot({ path: shotFail, fullPage: true }).catch(() => {});
    console.error(`screenshot of the failure: ${shotFail}`);
    throw e;
  } finally {
    await context.close();
    fs.rmSync(profile, { recursive: true, force: true });
  }
  console.log(`${checks.length} passed, 0 failed`);
}

main().catch((e) => {
  console.error(e && e.stack ? e.stack : String(e));
  console.log(`${checks.length} passed, 1 failed`);
  process.exit(1);
});
