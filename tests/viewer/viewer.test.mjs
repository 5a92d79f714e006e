// `dama view` in a real browser: Debian's chromium (software WebGL2) driven by puppeteer-core.
// Starts the server on a free port with the fixture's avatars (make_fixture.sh: `avatar`, and
// `long` as the transfer source), checks the API's refusals, then what the page draws.
//   DAMA_EXECUTABLE=build/apps/dama/dama DAMA_VIEWER_FIXTURE=dir node --test viewer.test.mjs
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import crypto from 'node:crypto';
import fs from 'node:fs';
import http from 'node:http';
import path from 'node:path';
import { after, before, test } from 'node:test';
import { fileURLToPath } from 'node:url';
import zlib from 'node:zlib';

const here = path.dirname(fileURLToPath(import.meta.url));
const viewerDir = path.resolve(here, '../../viewer');
const { default: puppeteer } = await import(
  path.join(viewerDir, 'node_modules/puppeteer-core/lib/esm/puppeteer/puppeteer-core.js'));

const dama = process.env.DAMA_EXECUTABLE || 'dama';
const fixture = process.env.DAMA_VIEWER_FIXTURE;
assert.ok(fixture, 'DAMA_VIEWER_FIXTURE must name the folder make_fixture.sh wrote');
const avatar = path.join(fixture, 'avatar');

let server;
let base;
let browser;
let page;

// ---- helpers ------------------------------------------------------------------------------

// A raw request: the path is sent exactly as given (fetch would normalise `..` and `%2e%2e`).
function request(method, rawPath, body) {
  return new Promise((resolve, reject) => {
    const url = new URL(base);
    const req = http.request({ host: url.hostname, port: url.port, method, path: rawPath,
                               headers: body ? { 'Content-Type': 'application/json',
                                                 'Content-Length': Buffer.byteLength(body) } : {} },
    (res) => {
      const chunks = [];
      res.on('data', (c) => chunks.push(c));
      res.on('end', () => resolve({ status: res.statusCode, body: Buffer.concat(chunks) }));
    });
    req.on('error', reject);
    if (body) req.write(body);
    req.end();
  });
}

const json = (reply) => JSON.parse(reply.body.toString());

// Decodes an 8-bit RGB(A) PNG (what chromium's screenshots are) into {width, height, rgba}.
function decodePng(buffer) {
  let offset = 8;
  let width = 0;
  let height = 0;
  let channels = 0;
  const idat = [];
  while (offset < buffer.length) {
    const length = buffer.readUInt32BE(offset);
    const type = buffer.toString('ascii', offset + 4, offset + 8);
    const data = buffer.subarray(offset + 8, offset + 8 + length);
    if (type === 'IHDR') {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      assert.equal(data[8], 8, 'PNG bit depth');
      channels = { 2: 3, 6: 4 }[data[9]];
      assert.ok(channels, `PNG colour type ${data[9]}`);
    } else if (type === 'IDAT') {
      idat.push(data);
    }
    offset += 12 + length;
  }
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const out = Buffer.alloc(width * height * 4, 255);
  const prev = Buffer.alloc(stride);
  const row = Buffer.alloc(stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= channels ? row[x - channels] : 0;
      const b = prev[x];
      const c = x >= channels ? prev[x - channels] : 0;
      const p = a + b - c;
      const pa = Math.abs(p - a);
      const pb = Math.abs(p - b);
      const pc = Math.abs(p - c);
      const paeth = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      const predictor = [0, a, b, (a + b) >> 1, paeth][filter];
      row[x] = (line[x] + predictor) & 255;
    }
    for (let x = 0; x < width; x++) {
      for (let k = 0; k < channels; k++) out[4 * (y * width + x) + k] = row[channels * x + k];
    }
    row.copy(prev);
  }
  return { width, height, rgba: out };
}

let lastStep = Date.now();
async function waitReady() {
  await page.waitForFunction('window.damaReady === true || window.damaError', { timeout: 30000 });
  console.log(`step: ${Date.now() - lastStep} ms: ${await page.$eval('#status', (e) => e.textContent)}`);
  lastStep = Date.now();
  const error = await page.evaluate('window.damaError');
  assert.equal(error, undefined, `the page failed: ${error}`);
}

// Foreground pixels of the 3D view (not the white background), each given the layer whose
// mean colour is nearest: counts by layer, and the foreground's extent.
async function look(layers) {
  const shot = decodePng(await (await page.$('#canvas')).screenshot());
  const counts = Object.fromEntries(layers.map((l) => [l.name, 0]));
  let foreground = 0;
  let minX = Infinity;
  let maxX = -Infinity;
  for (let y = 0; y < shot.height; y++) {
    for (let x = 0; x < shot.width; x++) {
      const i = 4 * (y * shot.width + x);
      const rgb = [0, 1, 2].map((k) => shot.rgba[i + k] / 255);
      if (Math.min(...rgb) > 0.92) continue;  // background (white)
      foreground++;
      minX = Math.min(minX, x);
      maxX = Math.max(maxX, x);
      let best = null;
      let bestDistance = Infinity;
      for (const l of layers) {
        if (!l.mean_color) continue;
        const d = Math.hypot(...rgb.map((v, k) => v - l.mean_color[k]));
        if (d < bestDistance) [best, bestDistance] = [l.name, d];
      }
      counts[best]++;
    }
  }
  return { counts, foreground, width: maxX - minX + 1, area: shot.width * shot.height };
}

// A digest of every file under `dir`: the inputs must come out of the session untouched.
function digest(dir) {
  const hash = crypto.createHash('sha256');
  for (const entry of fs.readdirSync(dir, { recursive: true }).sort()) {
    const file = path.join(dir, entry);
    if (fs.statSync(file).isFile()) hash.update(entry).update(fs.readFileSync(file));
  }
  return hash.digest('hex');
}
let inputsBefore;

async function layersNow() {
  return json(await request('GET', '/api/layers'));
}

// ---- fixture ------------------------------------------------------------------------------

before(async () => {
  inputsBefore = [avatar, path.join(fixture, 'long')].map(digest);
  server = spawn(dama, ['view', '--avatar', avatar, '--avatar', path.join(fixture, 'long'), '--motion',
                        path.join(fixture, 'motion.npz'), '--up', 'y', '--data',
                        path.join(fixture, 'data'), '--port', '0', '--iterations', '20',
                        '--refine-res', '64'],
  { stdio: ['ignore', 'pipe', 'inherit'] });
  base = await new Promise((resolve, reject) => {
    let text = '';
    server.stdout.on('data', (d) => {
      text += d;
      const m = text.match(/serving (http:\/\/[^ ]+\/)/);
      if (m) resolve(m[1]);
    });
    server.on('exit', (code) => reject(new Error(`dama view exited with ${code}`)));
  });
  browser = await puppeteer.launch({
    executablePath: process.env.DAMA_CHROMIUM || '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--enable-unsafe-swiftshader'],
    defaultViewport: { width: 640, height: 440 },
  });
  page = await browser.newPage();
  page.on('pageerror', (e) => console.log('page error:', e.stack));
});

after(async () => {
  if (browser) await browser.close();
  if (server) {
    const exited = new Promise((resolve) => server.on('exit', resolve));
    server.kill('SIGINT');
    const code = await exited;
    assert.equal(code, 0, 'dama view stops cleanly on Ctrl-C');
  }
  assert.deepEqual([avatar, path.join(fixture, 'long')].map(digest), inputsBefore,
                   'the input avatars are not modified');
});

// ---- the API ------------------------------------------------------------------------------

test('the API lists layers and refuses what it must', async () => {
  const layers = await layersNow();
  assert.deepEqual(layers.map((l) => l.name), ['skin', 'shoes', 'lower', 'upper', 'hair']);
  for (const l of layers) {
    assert.ok(l.gaussians > 0 && l.visible === true && Number.isInteger(l.label), JSON.stringify(l));
  }
  const refusals = [
    ['GET', '/../../etc/passwd', null, [400, 403, 404]],
    ['GET', '/%2e%2e/%2e%2e/etc/passwd', null, [400, 403, 404]],
    ['GET', '/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd', null, [400, 403, 404]],
    ['GET', '//etc/passwd', null, [400, 403, 404]],
    ['GET', '/node_modules/puppeteer-core/package.json', null, [403, 404]],
    ['GET', '/api/splats?layer=nope', null, [404]],
    ['GET', '/api/state?avatar=7', null, [404]],
    ['GET', '/api/state?avatar=x', null, [400]],
    ['GET', '/api/mesh?file=../avatar.json', null, [404]],
    ['POST', '/api/reorder', '{"order": [', [400]],
    ['POST', '/api/reorder', '[1, 2]', [400]],
    ['POST', '/api/reorder', '{"order": ["skin", "nope"]}', [404]],
    ['POST', '/api/remove', '{"layer": "nope"}', [404]],
    ['POST', '/api/remove', '{"layer": 3}', [400]],
    ['POST', '/api/frame', '{"frame": 99}', [404]],
    ['POST', '/api/transfer', '{"from": 5, "layer": "upper"}', [404]],
    ['POST', '/api/save', JSON.stringify({ out: avatar }), [400]],
    ['POST', '/api/save', JSON.stringify({ out: path.join(avatar, 'inside') }), [400]],
    ['POST', '/api/nothing', '{}', [404]],
    ['POST', '/api/remove', JSON.stringify({ layer: 'x'.repeat(2 << 20) }), [413]],
  ];
  for (const [method, p, body, expected] of refusals) {
    const r = await request(method, p, body);
    assert.ok(expected.includes(r.status), `${method} ${p} → ${r.status}, expected ${expected}`);
    if (p.startsWith('/api/') && r.status !== 413) assert.ok(json(r).error, `${p}: JSON error`);
  }
  assert.equal((await request('GET', '/api/layers')).status, 200, 'still serving');

  // A second server on the same port is refused, not sharing it.
  const second = spawn(dama, ['view', '--avatar', avatar, '--port', new URL(base).port],
                       { stdio: ['ignore', 'ignore', 'pipe'] });
  let stderr = '';
  second.stderr.on('data', (d) => { stderr += d; });
  const code = await new Promise((resolve) => second.on('exit', resolve));
  assert.equal(code, 2);
  assert.match(stderr, /cannot listen on 127\.0\.0\.1:\d+/);
});

test('one operation at a time: a second one gets 409', async () => {
  const slow = request('POST', '/api/transfer',
                       JSON.stringify({ avatar: 0, from: 1, layer: 'hair', refine: true }));
  await new Promise((r) => setTimeout(r, 200));
  const second = await request('POST', '/api/remove', JSON.stringify({ layer: 'hair' }));
  assert.equal(second.status, 409);
  const first = await slow;
  assert.equal(first.status, 200, first.body.toString());
  const state = json(first);
  assert.deepEqual(state.layers.map((l) => l.name), ['skin', 'shoes', 'lower', 'upper', 'hair', 'hair_2']);
  assert.equal(state.checks.body_penetration_exact_percent, 0);
  const removed = json(await request('POST', '/api/remove', JSON.stringify({ layer: 'hair_2' })));
  assert.equal(removed.layers.length, 5);
});

// ---- the page -----------------------------------------------------------------------------

test('the page draws the avatar and follows toggles, reorders, transfers and frames', async () => {
  const t0 = Date.now();
  await page.goto(base);
  await waitReady();
  console.log(`page ready in ${Date.now() - t0} ms`);
  let layers = await layersNow();
  const first = await look(layers);
  assert.ok(first.foreground > 0.03 * first.area && first.foreground < 0.6 * first.area,
            `avatar drawn: ${first.foreground} of ${first.area} pixels`);
  assert.ok(first.counts.upper > 0.05 * first.foreground, JSON.stringify(first.counts));

  // Hiding the upper layer removes its colour from the torso.
  await page.click('li[data-layer="upper"] input[type="checkbox"]');
  await waitReady();
  const hidden = await look(layers);
  assert.equal((await layersNow()).find((l) => l.name === 'upper').visible, false);
  assert.ok(hidden.counts.upper < 0.5 * first.counts.upper,
            `upper pixels ${first.counts.upper} → ${hidden.counts.upper}`);
  await page.click('li[data-layer="upper"] input[type="checkbox"]');
  await waitReady();

  // A transfer adds a layer: the long shirt of the second avatar, over the trousers.
  await page.select('#transfer-source', '1:upper');
  await page.click('#transfer');
  await waitReady();
  layers = await layersNow();
  assert.deepEqual(layers.map((l) => l.name), ['skin', 'shoes', 'lower', 'upper', 'upper_2', 'hair']);
  assert.equal(await page.$$eval('#layers li', (l) => l.length), 6);
  const long = await look(layers);
  const upperOf = (v) => v.counts.upper + v.counts.upper_2;
  assert.ok(long.counts.lower < 0.5 * first.counts.lower && upperOf(long) > first.counts.upper,
            `lower ${first.counts.lower} → ${long.counts.lower}, upper ${first.counts.upper} → ` +
            `${upperOf(long)}`);

  // Reordering: the trousers moved out over the long shirt (twice "move outwards") take back
  // the pixels where the two overlap.
  for (let i = 0; i < 2; i++) {
    await page.click('li[data-layer="lower"] button[title^="move outwards"]');
    await waitReady();
  }
  layers = await layersNow();
  assert.deepEqual(layers.map((l) => l.name), ['skin', 'shoes', 'upper', 'upper_2', 'lower', 'hair']);
  const tucked = await look(layers);
  assert.ok(tucked.counts.lower > 0.8 * first.counts.lower && upperOf(tucked) < upperOf(long),
            `lower ${long.counts.lower} → ${tucked.counts.lower}`);
  assert.match(await page.$eval('#checks', (t) => t.textContent), /body penetration \(exact\)0\.00 %/);

  // Remove the long shirt again; save the composition as a new avatar.
  await page.click('li[data-layer="upper_2"] button[title="remove"]');
  await waitReady();
  layers = await layersNow();
  assert.equal(layers.length, 5);
  const saved = path.join(fixture, `saved_${process.pid}`);
  await page.$eval('#save-path', (el, v) => { el.value = v; }, saved);
  await page.click('#save');
  await page.waitForFunction(() => /saved|save:/.test(document.getElementById('status').textContent));
  console.log(await page.$eval('#status', (e) => e.textContent));
  assert.match(await page.$eval('#status', (e) => e.textContent), /^saved /);
  const savedJson = JSON.parse(fs.readFileSync(path.join(saved, 'avatar.json'), 'utf8'));
  assert.deepEqual(savedJson.layers.map((l) => l.name), layers.map((l) => l.name));
  fs.rmSync(saved, { recursive: true });

  // The frame slider: frame 0 is the rest pose (arms out), frame 1 lowers both arms.
  const widths = [];
  for (const frame of [0, 1]) {
    await page.$eval('#frame', (el, f) => {
      el.value = f;
      el.dispatchEvent(new Event('input'));
    }, frame);
    await waitReady();
    widths.push((await look(layers)).width);
  }
  assert.ok(widths[1] < 0.85 * widths[0], `silhouette widths ${widths}`);
  assert.match(await page.$eval('#frame-label', (e) => e.textContent), /frame 2 \/ 2/);

  // Play steps on through the frames (from frame 2 back to frame 1); pause stops it.
  await page.click('#play');
  await page.waitForFunction(
    () => /frame 1 \/ 2/.test(document.getElementById('frame-label').textContent), { timeout: 30000 });
  await page.click('#play');
  assert.equal(await page.$eval('#play', (e) => e.textContent), 'play');
  await waitReady();
  await page.$eval('#frame', (el) => {
    el.value = 0;
    el.dispatchEvent(new Event('input'));
  });
  await waitReady();

  // The dataset's cameras as viewpoints: train_001 looks from the side (90°), where the
  // outstretched arms of frame 1 are seen end on.
  assert.equal(await page.$eval('#viewpoint', (e) => e.hidden), false);
  const cameras = await page.$$eval('#viewpoint option', (o) => o.slice(1).map((x) => x.textContent));
  assert.deepEqual(cameras, ['train_000', 'train_001', 'train_002', 'train_003', 'test_000']);
  const front = (await look(layers)).width;
  await page.select('#viewpoint', '1');
  let side = front;
  for (let i = 0; i < 20 && side > 0.6 * front; i++) {
    await new Promise((r) => setTimeout(r, 500));
    side = (await look(layers)).width;
  }
  assert.ok(side < 0.6 * front, `silhouette width ${front} → ${side} from the side camera`);
  console.log(`viewpoint train_001: silhouette width ${front} → ${side} px`);

  // Every download link answers with a file.
  const links = await page.$$eval('#downloads a', (as) => as.map((a) => a.getAttribute('href')));
  assert.ok(links.length >= layers.length + 1, JSON.stringify(links));
  for (const href of links) {
    const r = await request('GET', href);
    assert.equal(r.status, 200, href);
    assert.ok(r.body.length > 100, `${href}: ${r.body.length} bytes`);
  }
  console.log(`page checks done in ${Date.now() - t0} ms`);
});
