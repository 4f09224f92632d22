// The tablet page in a real browser: Debian's chromium, headless, driven by playwright-core.
//   node tablet.test.mjs URL SCREENSHOT_DIR
// URL is a running reacq-tablet whose camera a streamer feeds with real frames (see
// tests/client/browser_test.sh, which starts the server, the streamer and the gateway).
//
// Checks, in order (each failure ends the test with a message and exit status 1):
//  0. safety (the gateway serves HTTPS; env LOGIN_TOKEN is its login token, SPKI the pinned
//     public key of its certificate): the page asks for the login token; a mutation without
//     login is refused (401); a wrong token is refused; after login a cross-site form POST from
//     another origin is refused (and teaches nothing); a 20 MB body gets 413; the login survives
//     a reload (sessionStorage);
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
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';

const [url, shotDir] = process.argv.slice(2);
if (!url || !shotDir) {
  console.error('usage: node tablet.test.mjs URL SCREENSHOT_DIR');
  process.exit(2);
}
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
const loginToken = process.env.LOGIN_TOKEN || '';
const spki = process.env.SPKI || '';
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
           '--disable-background-networking', '--disable-component-update', '--disable-sync',
           ...(spki ? [`--ignore-certificate-errors-spki-list=${spki}`] : [])],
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
  // Another origin, as a hostile page would be: it auto-submits a "simple" form POST (no
  // preflight) to the gateway's teach endpoint, with a body that parses as JSON.
  const evil = http.createServer((req, res) => {
    res.writeHead(200, { 'Content-Type': 'text/html' });
    res.end(`<!DOCTYPE html><form id="f" method="POST" action="${url}api/teach" enctype="text/plain">
      <input name='{"name":"evil","frame_id":1,"polygon":[[0,0],[99,0],[99,99]],"x":"' value='"}'>
      </form><script>document.getElementById('f').submit();</script>`);
  });
  await new Promise((r) => evil.listen(0, '127.0.0.1', r));
  const evilUrl = `http://127.0.0.1:${evil.address().port}/`;
  try {
    await page.goto(url);

    // 0. safety
    if (!url.startsWith('https://')) fail(`the gateway is not served over HTTPS: ${url}`);
    await page.waitForSelector('#login:not([hidden])', { timeout: 10000 })
      .catch(() => fail('the page does not ask for the login token'));
    const unauth = await page.evaluate(async () => {
      const r = await fetch('/api/teach', { method: 'POST', headers: { 'Content-Type': 'application/json' },
                                            body: JSON.stringify({ name: 'sneaky', frame_id: 1, polygon: [[0, 0], [50, 0], [50, 50]] }) });
      return { status: r.status, body: await r.json().catch(() => null) };
    });
    if (unauth.status !== 401) fail(`a teach without login got HTTP ${unauth.status}, not 401`);
    const unauthDelete = await page.evaluate(async () => (await fetch('/api/objects/1', { method: 'DELETE' })).status);
    if (unauthDelete !== 401) fail(`a delete without login got HTTP ${unauthDelete}, not 401`);
    pass(`over HTTPS the page asks for the login token; mutations without login are refused (teach ${unauth.status} ${unauth.body && unauth.body.error.code}, delete ${unauthDelete})`);
    await page.fill('#login-token', 'not-the-token');
    await page.click('#login-button');
    await page.waitForFunction(() => document.getElementById('login-error').textContent.includes('UNAUTHENTICATED'),
                               null, { timeout: 10000 }).catch(() => fail('a wrong login token is not refused'));
    pass('a wrong login token is refused');
    await page.fill('#login-token', loginToken);
    await page.click('#login-button');
    await page.waitForSelector('#login', { state: 'hidden', timeout: 10000 })
      .catch(() => fail('login with the right token did not close the login box'));
    pass('login with the token');

    // Cross-site form POST, with the victim logged in (its session cookie exists).
    const evilPage = await context.newPage();
    const teachResponse = evilPage.waitForResponse((r) => r.url().startsWith(`${url}api/teach`), { timeout: 15000 });
    await evilPage.goto(evilUrl);
    const crossSite = await teachResponse.catch(() => fail('the cross-site form POST did not reach the gateway'));
    const crossBody = await crossSite.text().catch(() => '');
    if (crossSite.status() !== 403 && crossSite.status() !== 401) {
      fail(`a cross-site form POST got HTTP ${crossSite.status()}: ${crossBody}`);
    }
    await evilPage.close();
    const afterEvil = await page.evaluate(async () => (await (await fetch('/api/objects')).json()).objects.map((o) => o.name));
    if (afterEvil.includes('evil')) fail('the cross-site form POST taught an object');
    pass(`a cross-site form POST from ${evilUrl} is refused (HTTP ${crossSite.status()}: ${crossBody.slice(0, 90)}...) and teaches nothing`);

    // 20 MB body.
    const big = await page.evaluate(async () => {
      const body = JSON.stringify({ name: 'big', pad: 'x'.repeat(20 * 1024 * 1024) });
      try {
        const r = await fetch('/api/teach', { method: 'POST', headers: { 'Content-Type': 'application/json' }, body });
        return { status: r.status, bytes: body.length };
      } catch (e) {
        return { status: 0, error: String(e), bytes: body.length };
      }
    });
    if (big.status !== 413) fail(`a ${big.bytes}-byte body got ${big.status || big.error}, not 413`);
    pass(`a ${(big.bytes / 1e6).toFixed(1)} MB body gets 413`);

    await page.reload();
    await page.waitForFunction(() => window.reacqLoggedIn && window.reacqLoggedIn(), null, { timeout: 10000 })
      .catch(() => fail('after a reload the page is not logged in again from sessionStorage'));
    if (await page.isVisible('#login')) fail('after a reload the page asks for the token again');
    pass('after a reload the login is kept (sessionStorage), no prompt');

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
    const delSel = '#objects li[data-name="left wall"] .delete-btn';
    await page.click(delSel);
    // The list is rebuilt every 3 s: the armed first click must survive a rebuild between the two
    // clicks (it once did not, and a loaded CI machine caught it).
    await page.$eval(delSel, (b) => { b.dataset.beforeRefresh = '1'; });
    await page.evaluate(() => window.reacqRefreshObjects());
    if (await page.$eval(delSel, (b) => b.dataset.beforeRefresh === '1')) {
      fail('the object list was not rebuilt by a refresh');
    }
    const armedText = await page.$eval(delSel, (b) => b.textContent);
    if (armedText !== 'Really delete?') fail(`after a list refresh the armed delete button reads "${armedText}"`);
    await page.click(delSel);
    await page.waitForFunction(() => !document.querySelector('#objects li[data-name="left wall"]'),
                               null, { timeout: 10000 }).catch(() => fail('delete did not remove it from the list'));
    pass('delete from the list (two clicks, a list refresh between them keeps the first)');
    if (consoleErrors.length) fail(`errors in the page console: ${consoleErrors.join(' | ')}`);
    pass('no errors in the page console');
  } catch (e) {
    const shotFail = path.join(shotDir, 'tablet-failure.png');
    await page.screenshot({ path: shotFail, fullPage: true }).catch(() => {});
    console.error(`screenshot of the failure: ${shotFail}`);
    throw e;
  } finally {
    evil.close();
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
