// Figures of `dama view` in headless chromium (software WebGL2 here): page-ready time, the
// round trip of a reorder and of a transfer (server alone, and click → page redrawn), the
// server's peak memory.
//   node bench/bench_viewer.mjs --avatar A [--source B] [--rounds 3] [--dama build/apps/dama/dama]
// A is the avatar shown; B (default A) gives the transferred layer (its outermost garment).
// Reorder swaps A's two outermost garment layers.
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const { default: puppeteer } = await import(path.join(
  here, '../viewer/node_modules/puppeteer-core/lib/esm/puppeteer/puppeteer-core.js'));

const args = { rounds: 3, dama: path.join(here, '../build/apps/dama/dama') };
for (let i = 2; i < process.argv.length; i += 2) args[process.argv[i].slice(2)] = process.argv[i + 1];
if (!args.avatar) throw new Error('--avatar is required');
args.source = args.source || args.avatar;
const rounds = Number(args.rounds);

const server = spawn(args.dama, ['--quiet', 'view', '--avatar', args.avatar, '--avatar', args.source,
                                 '--port', '0'], { stdio: ['ignore', 'pipe', 'inherit'] });
const base = await new Promise((resolve, reject) => {
  let text = '';
  server.stdout.on('data', (d) => {
    text += d;
    const m = text.match(/serving (http:\/\/[^ ]+\/)/);
    if (m) resolve(m[1]);
  });
  server.on('exit', (code) => reject(new Error(`dama view exited with ${code}`)));
});
const api = async (p, body) => {
  const res = await fetch(base + p.slice(1), body === undefined ? {} : {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
  const reply = await res.json();
  if (!res.ok) throw new Error(`${p}: ${reply.error}`);
  return reply;
};
const median = (xs) => [...xs].sort((a, b) => a - b)[Math.floor(xs.length / 2)];
const timed = async (fn) => {
  const t0 = performance.now();
  await fn();
  return performance.now() - t0;
};

const layers = await api('/api/layers');
const gaussians = layers.reduce((n, l) => n + l.gaussians, 0);
const garments = layers.filter((l) => ['upper', 'lower', 'outer'].includes(l.label_name));
if (garments.length < 2) throw new Error('the avatar needs two garment layers to reorder');
const [inner, outer] = garments.slice(-2).map((l) => l.name);
const sourceLayers = (await api('/api/overview')).avatars[1].layers;
const moved = sourceLayers.filter((l) => ['upper', 'lower', 'outer'].includes(l.label_name)).pop().name;

const browser = await puppeteer.launch({
  executablePath: process.env.DAMA_CHROMIUM || '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--enable-unsafe-swiftshader'],
  defaultViewport: { width: 1000, height: 700 },
});
const ready = (page) => page.waitForFunction('window.damaReady === true || window.damaError',
                                             { timeout: 300000 });
const pageReady = [];
let page;
for (let r = 0; r < rounds; r++) {
  if (page) await page.close();
  page = await browser.newPage();
  pageReady.push(await timed(async () => {
    await page.goto(base);
    await ready(page);
  }));
}

const serverReorder = [];
const pageReorder = [];
const serverTransfer = [];
for (let r = 0; r < rounds; r++) {
  serverReorder.push(await timed(() => api('/api/reorder', { order: [outer, inner] })));  // swap
  serverReorder.push(await timed(() => api('/api/reorder', { order: [inner, outer] })));  // back
  let state;
  serverTransfer.push(await timed(async () => {
    state = await api('/api/transfer', { from: 1, layer: moved, refine: false });
  }));
  await api('/api/remove', { layer: state.layers.find((l) => !layers.some((o) => o.name === l.name)).name });
  await page.reload();
  await ready(page);
  pageReorder.push(await timed(async () => {
    await page.evaluate(() => { window.damaReady = false; });
    await page.click(`li[data-layer="${inner}"] button[title^="move outwards"]`);
    await ready(page);
  }));
  await api('/api/reorder', { order: [inner, outer] });
}
const pageTransfer = [];
for (let r = 0; r < rounds; r++) {
  await page.reload();
  await ready(page);
  pageTransfer.push(await timed(async () => {
    await page.evaluate(() => { window.damaReady = false; });
    await page.select('#transfer-source', `1:${moved}`);
    await page.click('#transfer');
    await ready(page);
  }));
  const state = await api('/api/state');
  await api('/api/remove', { layer: state.layers.find((l) => !layers.some((o) => o.name === l.name)).name });
}
const status = fs.readFileSync(`/proc/${server.pid}/status`, 'utf8');
const peakMiB = Number(status.match(/VmHWM:\s+(\d+) kB/)[1]) / 1024;
await browser.close();
server.kill('SIGINT');

const ms = (xs) => `${(median(xs) / 1000).toFixed(2)} s`;
console.log(`avatar ${args.avatar}: ${gaussians} Gaussians in ${layers.length} layers; ` +
            `medians of ${rounds} rounds`);
console.log(`| page ready | reorder (server) | reorder (click → drawn) | transfer, no refinement (server) | transfer (click → drawn) | server peak memory |`);
console.log(`| ---: | ---: | ---: | ---: | ---: | ---: |`);
console.log(`| ${ms(pageReady)} | ${ms(serverReorder)} | ${ms(pageReorder)} | ${ms(serverTransfer)} | ` +
            `${ms(pageTransfer)} | ${peakMiB.toFixed(0)} MiB |`);
