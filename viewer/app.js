// The page of `dama view`: draws each layer of the shown avatar as one splat scene of
// gaussian-splats-3d (2D surfel mode) and drives the server's API (/api/, see
// src/dama/server/http_server.h). window.damaReady is true once every visible layer is drawn,
// false while a change is loading.
import * as GS from '@mkkellogg/gaussian-splats-3d';

const $ = (id) => document.getElementById(id);
const page = { avatar: 0, overview: null, state: null, viewer: null, scenes: [], playing: false,
               loadedAvatar: -1 };
window.damaReady = false;

async function api(path, body) {
  const options = body === undefined ? {} : {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) };
  const res = await fetch(path, options);
  const reply = await res.json().catch(() => ({ error: `HTTP ${res.status}` }));
  if (!res.ok) throw new Error(reply.error || `HTTP ${res.status}`);
  return reply;
}

function status(text, error = false) {
  $('status').textContent = text;
  $('status').classList.toggle('error', error);
}

function failed(e) {  // a refused request changes nothing: the page is still drawn
  status(e.message, true);
  window.damaReady = true;
}

// Runs one server operation with the panel locked; long ones show the server's progress.
async function operation(label, fn) {
  window.damaReady = false;
  document.body.classList.add('busy');
  status(`${label}…`);
  const t0 = performance.now();
  const poll = setInterval(async () => {
    const p = await api('/api/progress').catch(() => null);
    if (p && p.running && p.total > 0) status(`${label}: ${p.stage} ${p.done}/${p.total}`);
  }, 500);
  try {
    const state = await fn();
    clearInterval(poll);
    await show(state);
    status(`${label}: done in ${((performance.now() - t0) / 1000).toFixed(2)} s`);
  } catch (e) {
    clearInterval(poll);
    failed(new Error(`${label}: ${e.message}`));
  } finally {
    document.body.classList.remove('busy');
  }
}

// ---- drawing ------------------------------------------------------------------------------

function frameBounds(bounds) {
  const lo = bounds ? bounds.min : [-0.5, 0, -0.5];
  const hi = bounds ? bounds.max : [0.5, 1.8, 0.5];
  const centre = lo.map((v, i) => (v + hi[i]) / 2);
  const size = Math.max(...hi.map((v, i) => v - lo[i]));
  const distance = 1.25 * size;  // the whole body in the viewer's 50° field of view
  return { centre, position: [centre[0], centre[1] + 0.05 * size, centre[2] + distance] };
}

function createViewer(bounds) {
  const f = frameBounds(bounds);
  page.viewer = new GS.Viewer({
    rootElement: $('canvas'),
    cameraUp: [0, 1, 0],  // dama's worlds are y-up
    initialCameraPosition: f.position,
    initialCameraLookAt: f.centre,
    splatRenderMode: GS.SplatRenderMode.TwoD,  // 2DGS surfels: flat discs
    renderMode: GS.RenderMode.OnChange,
    sceneRevealMode: GS.SceneRevealMode.Instant,
    sharedMemoryForWorkers: false,  // no COOP/COEP headers needed
    gpuAcceleratedSort: false,
    enableOptionalEffects: true,  // per-scene visibility
    logLevel: GS.LogLevel.None,
  });
  withoutSplatTree(page.viewer);
  page.viewer.start();
  window.damaViewer = page.viewer;  // for scripts and tests
}

// The library builds an octree of the splats in a worker after every load (for view-frustum
// culling and picking, which a whole avatar in view does not need); it takes seconds on a CPU
// and races with the next load. Every splat is sorted instead.
function withoutSplatTree(viewer) {
  const skip = (mesh) => { if (mesh) mesh.buildSplatTree = () => Promise.resolve(); };
  skip(viewer.splatMesh);
  const create = viewer.createSplatMesh.bind(viewer);
  viewer.createSplatMesh = () => {
    create();
    skip(viewer.splatMesh);
  };
}

function resetView() {
  const f = frameBounds(page.state.bounds);
  const v = page.viewer;
  v.camera.position.set(...f.position);
  v.camera.up.set(0, 1, 0);
  v.controls.target.set(...f.centre);
  v.camera.fov = 50;
  v.camera.updateProjectionMatrix();
  v.controls.update();
  v.forceRenderNextFrame();
}

function applyViewpoint(cam) {
  const v = page.viewer;
  const f = frameBounds(page.state.bounds);
  const d = Math.hypot(...f.centre.map((c, i) => c - cam.position[i]));
  const n = Math.hypot(...cam.forward);
  v.camera.position.set(...cam.position);
  v.controls.target.set(...cam.position.map((p, i) => p + (d * cam.forward[i]) / n));
  v.camera.fov = cam.fov_y_deg;
  v.camera.aspect = cam.width / cam.height;
  v.camera.updateProjectionMatrix();
  v.controls.update();
  v.forceRenderNextFrame();
}

const nextFrame = () => new Promise((r) => requestAnimationFrame(() => r()));

// The library fades a new scene in over many frames and renders every frame until the fade
// is done; the layers are shown at once instead (a software-rendered frame can take a second).
function skipFadeIn() {
  const mesh = page.viewer.splatMesh;
  if (mesh && mesh.visibleRegionBufferRadius !== undefined) {
    mesh.visibleRegionRadius = mesh.visibleRegionBufferRadius;
    mesh.visibleRegionFadeStartRadius = mesh.visibleRegionBufferRadius;
  }
}

async function untilDrawn() {
  const v = page.viewer;
  while (!v.splatRenderReady || v.sortRunning || v.isLoadingOrUnloading()) await nextFrame();
  skipFadeIn();
  v.forceRenderNextFrame();
  await nextFrame();
  await nextFrame();
}

// Loads the layers whose splats changed (a new revision), then applies visibility. The library
// rebuilds every remaining scene when one is removed (and its splat tree in a worker that a
// following load races with), so any change reloads all layers; additions alone only add.
// page.scenes: "name@revision" of each loaded scene, in the library's order.
async function loadScenes(state) {
  window.damaReady = false;
  const v = page.viewer;
  const key = (l) => `${l.name}@${l.revision}`;
  const wanted = state.layers.filter((l) => l.gaussians > 0);
  const wantedKeys = new Set(wanted.map(key));
  const stale = page.loadedAvatar !== page.avatar || page.scenes.some((k) => !wantedKeys.has(k));
  const t0 = performance.now();
  if (stale && page.scenes.length > 0) {
    await v.removeSplatScenes([...page.scenes.keys()], false);
    page.scenes = [];
  }
  const missing = wanted.filter((l) => !page.scenes.includes(key(l)));
  if (missing.length > 0) {
    // Fetched here, so that a failed request is reported (the library's loader hangs on one).
    const urls = await Promise.all(missing.map(async (l) => {
      const res = await fetch(
        `/api/splats?avatar=${page.avatar}&layer=${encodeURIComponent(l.name)}&r=${l.revision}`);
      if (!res.ok) throw new Error(`layer ${l.name}: ${(await res.json()).error}`);
      return URL.createObjectURL(await res.blob());
    }));
    try {
      await v.addSplatScenes(urls.map((path) => ({
        path, format: GS.SceneFormat.Ply, showLoadingUI: false, splatAlphaRemovalThreshold: 1,
      })), false);
    } finally {
      urls.forEach((u) => URL.revokeObjectURL(u));
    }
    page.scenes.push(...missing.map(key));
  }
  const t1 = performance.now();
  page.loadedAvatar = page.avatar;
  applyVisibility(state);
  await untilDrawn();
  window.damaTimes = { load_ms: t1 - t0, draw_ms: performance.now() - t1 };  // the last change
  window.damaReady = true;
}

function applyVisibility(state) {
  const visible = new Map(state.layers.map((l) => [`${l.name}@${l.revision}`, l.visible]));
  page.scenes.forEach((k, i) => { page.viewer.getSplatScene(i).visible = visible.get(k); });
  page.viewer.forceRenderNextFrame();
}

// ---- panel --------------------------------------------------------------------------------

function button(text, title, onclick, disabled = false) {
  const b = document.createElement('button');
  b.textContent = text;
  b.title = title;
  b.disabled = disabled;
  b.onclick = onclick;
  return b;
}

function renderLayers(state) {
  const list = $('layers');
  list.replaceChildren();
  const names = state.layers.map((l) => l.name);
  state.layers.map((l, i) => [l, i]).reverse().forEach(([layer, i]) => {
    const li = document.createElement('li');
    li.dataset.layer = layer.name;
    const toggle = document.createElement('input');
    toggle.type = 'checkbox';
    toggle.checked = layer.visible;
    toggle.title = 'visible';
    toggle.onchange = async () => {
      window.damaReady = false;
      try {
        const s = await api('/api/visibility', { avatar: page.avatar, layer: layer.name,
                                                 visible: toggle.checked });
        await show(s);
      } catch (e) {
      failed(e);
    }
    };
    const swatch = document.createElement('span');
    swatch.className = 'swatch';
    swatch.style.background = layer.color;
    const name = document.createElement('span');
    name.className = 'name';
    name.textContent = `${layer.name}`;
    name.title = `label ${layer.label_name}`;
    const count = document.createElement('span');
    count.className = 'count';
    count.textContent = layer.gaussians.toLocaleString('en');
    const swap = (a, b) => operation(`reorder ${names[b]} and ${names[a]}`, () =>
      api('/api/reorder', { avatar: page.avatar, order: [names[b], names[a]] }));
    li.append(toggle, swatch, name, count,
      button('↑', 'move outwards (over the layer above)', () => swap(i, i + 1), i + 1 >= names.length),
      button('↓', 'move inwards (under the layer below)', () => swap(i - 1, i), i === 0),
      button('✕', 'remove', () => operation(`remove ${layer.name}`, () =>
        api('/api/remove', { avatar: page.avatar, layer: layer.name })), names.length < 2));
    list.append(li);
  });
}

function renderChecks(state) {
  const c = state.checks;
  const rows = [
    ['body penetration (paper metric)', c.body_penetration_paper_percent],
    ['body penetration (exact)', c.body_penetration_exact_percent],
    ['layer order: offsets below a lower layer', c.worst_layer_offset_violation_percent],
    ['layer order: heights below a lower layer', c.worst_layer_height_violation_percent],
  ];
  const table = $('checks');
  table.replaceChildren();
  for (const [label, value] of rows) {
    const tr = table.insertRow();
    tr.className = value > 0 ? 'bad' : '';
    tr.insertCell().textContent = label;
    tr.insertCell().textContent = `${value.toFixed(2)} %`;
  }
  table.title = c.summary;
}

function renderTransfer(state) {
  const source = $('transfer-source');
  source.replaceChildren();
  page.overview.avatars.forEach((a) => {
    const layers = a.index === page.avatar ? state.layers : a.layers;
    const group = document.createElement('optgroup');
    group.label = `${a.index}: ${a.title}`;
    for (const l of layers) {
      const o = document.createElement('option');
      o.value = `${a.index}:${l.name}`;
      o.textContent = `${l.name} (${l.label_name}, ${l.gaussians.toLocaleString('en')})`;
      group.append(o);
    }
    source.append(group);
  });
  const replace = $('transfer-replace');
  replace.replaceChildren(new Option('(nothing)', ''));
  for (const l of state.layers) replace.append(new Option(l.name, l.name));
}

async function renderDownloads(state) {
  const list = $('downloads');
  list.replaceChildren();
  const link = (href, text) => {
    const li = document.createElement('li');
    const a = document.createElement('a');
    a.href = href;
    a.textContent = text;
    a.download = '';
    li.append(a);
    list.append(li);
  };
  const base = `/api/splats?avatar=${page.avatar}&download=1&v=${state.version}&layer=`;
  link(base + 'full', 'full.ply (visible layers)');
  for (const l of state.layers) {
    if (l.gaussians > 0) link(base + encodeURIComponent(l.name), `${l.name}.ply`);
  }
  const meshes = await api(`/api/meshes?avatar=${page.avatar}`).catch(() => []);
  for (const m of meshes) link(`/api/mesh?avatar=${page.avatar}&file=${encodeURIComponent(m)}`, m);
}

async function show(state) {
  page.state = state;
  renderLayers(state);
  renderChecks(state);
  renderTransfer(state);
  renderDownloads(state);
  const frames = state.frames;
  $('motion-section').hidden = frames === 0;
  if (frames > 0) {
    $('frame').max = frames - 1;
    if (state.frame >= 0) $('frame').value = state.frame;
    $('frame-label').textContent = state.frame < 0 ? 'own pose' : `frame ${state.frame + 1} / ${frames}`;
  }
  await loadScenes(state);
}

async function showFrame(frame) {
  window.damaReady = false;
  const state = await api('/api/frame', { avatar: page.avatar, frame });
  await show(state);
}

async function play() {
  page.playing = !page.playing;
  $('play').textContent = page.playing ? 'pause' : 'play';
  const fps = page.overview.fps || 30;
  while (page.playing) {
    const t0 = performance.now();
    const next = (Math.max(page.state.frame, -1) + 1) % page.state.frames;
    try {
      await showFrame(next);
    } catch (e) {
      status(e.message, true);
      break;
    }
    const wait = 1000 / fps - (performance.now() - t0);
    if (wait > 0) await new Promise((r) => setTimeout(r, wait));
  }
  page.playing = false;
  $('play').textContent = 'play';
}

function wire() {
  $('avatar').onchange = async () => {
    page.avatar = Number($('avatar').value);
    await operation('load', () => api(`/api/state?avatar=${page.avatar}`));
    resetView();
  };
  $('transfer').onclick = () => {
    const [from, ...rest] = $('transfer-source').value.split(':');
    const layer = rest.join(':');
    const replace = $('transfer-replace').value;
    const refine = $('transfer-refine').checked;
    operation(`transfer ${layer}${refine ? ' (refined)' : ''}`, () => api('/api/transfer', {
      avatar: page.avatar, from: Number(from), layer, refine, replace: replace ? [replace] : [] }));
  };
  $('frame').oninput = () => showFrame(Number($('frame').value)).catch(failed);
  $('play').onclick = play;
  $('own-pose').onclick = () => { page.playing = false; showFrame(-1).catch(failed); };
  $('reset-view').onclick = resetView;
  $('viewpoint').onchange = () => {
    const cam = page.overview.cameras[Number($('viewpoint').value)];
    if (cam) applyViewpoint(cam);
  };
  $('save').onclick = async () => {
    const out = $('save-path').value.trim();
    document.body.classList.add('busy');
    try {
      const r = await api('/api/save', { avatar: page.avatar, out });
      status(`saved ${r.gaussians.toLocaleString('en')} Gaussians to ${r.out}`);
    } catch (e) {
      status(`save: ${e.message}`, true);
    } finally {
      document.body.classList.remove('busy');
    }
  };
}

async function main() {
  const t0 = performance.now();
  page.overview = await api('/api/overview');
  for (const a of page.overview.avatars) $('avatar').append(new Option(`${a.index}: ${a.title}`, a.index));
  page.overview.cameras.forEach((c, i) => $('viewpoint').append(new Option(c.name, i)));
  $('viewpoint').hidden = page.overview.cameras.length === 0;
  const state = await api(`/api/state?avatar=${page.avatar}`);
  createViewer(state.bounds);
  wire();
  await show(state);
  window.damaReadyMs = performance.now() - t0;
  status(`ready in ${(window.damaReadyMs / 1000).toFixed(2)} s`);
}

main().catch((e) => { status(e.message, true); window.damaError = e.message; });
