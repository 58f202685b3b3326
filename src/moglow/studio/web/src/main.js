// moglow studio's page: model, speech, style (sliders, drawn or CSV curves, a root path), takes,
// generation with progress, the generations of the session, and the takes played in sync with
// the audio on one timeline. `window.studio` exposes the state for scripts and tests.
import { get, postFile, postJSON, waitJob } from './api.js';
import { drawLine, drawMarks, drawStylePlot, drawWaveform } from './plot.js';
import { LiveStream } from './live.js';
import { Viewer } from './viewer.js';

const $ = (id) => document.getElementById(id);
const state = { models: [], model: null, speech: null, style: {}, root: null, generation: null, generations: [], live: null };
const audio = $('audio');
const viewer = new Viewer($('viewer'));

function showError(e) { $('error').textContent = e ? e.message || String(e) : ''; }
async function guarded(work) {
  showError(null);
  try { return await work(); } catch (e) { showError(e); return undefined; }
}

// -- model --------------------------------------------------------------------------------------
async function loadModels() {
  state.models = await get('/api/models');
  $('model').innerHTML = state.models.map((m) => `<option value="${m.id}">${escape(m.name)}</option>`).join('');
  selectModel(state.models[0]?.id);
}

function selectModel(id) {
  const model = state.models.find((m) => m.id === id);
  state.model = model;
  if (!model) return;
  const body = model.body === 'full' ? 'full body' : 'upper body (hip-centric)';
  const style = model.style.length ? model.style.map((c) => c.name).join(', ') : 'none (speech only)';
  $('model-info').textContent = `${body}; ${model.root_control ? 'follows a drawn root path' : 'no root control'}; style: ${style}; ${model.fps} fps`;
  $('model-inspect').textContent = model.inspect;
  state.style = {};
  $('style').innerHTML = '';
  model.style.forEach((channel) => $('style').appendChild(styleControl(channel)));
  $('root-section').hidden = !model.root_control;
  state.root = null;
  drawFloor();
}

// -- speech -------------------------------------------------------------------------------------
async function loadSpeechList(selected) {
  const { uploads, workdir } = await get('/api/speech');
  const options = ['<option value="">(choose speech)</option>',
    ...uploads.map((u) => `<option value="${u.id}">${escape(u.name)} (${u.seconds.toFixed(1)} s)</option>`),
    ...workdir.map((name) => `<option value="pick:${escape(name)}">work folder: ${escape(name)}</option>`)];
  $('speech').innerHTML = options.join('');
  if (selected) $('speech').value = selected;
}

async function useSpeech(info) {
  state.speech = await get(`/api/speech/${info.id}`);
  await loadSpeechList(info.id);
  drawWaveform($('wave'), state.speech.waveform);
  document.querySelectorAll('canvas.curve').forEach((c) => c.redraw());
}

$('wav-file').addEventListener('change', () => guarded(async () => {
  const file = $('wav-file').files[0];
  if (file) await useSpeech(await postFile('/api/speech', file));
}));

$('speech').addEventListener('change', () => guarded(async () => {
  const value = $('speech').value;
  if (!value) return;
  await useSpeech(value.startsWith('pick:') ? await postJSON('/api/speech/pick', { name: value.slice(5) }) : { id: value });
}));

// -- style: a slider (constant), a curve drawn over the speech's timeline, or a CSV -------------
function styleControl(channel) {
  const qs = channel.percentiles;
  const values = Object.values(qs);
  const low = values.length ? Math.min(...values) : 0, high = values.length ? Math.max(...values) : 1;
  const span = high - low || 1;
  const marked = ['15', '50', '85'].filter((q) => q in qs);
  const box = document.createElement('div');
  box.className = 'channel';
  box.innerHTML = `
    <div class="row"><b>${escape(channel.name)}</b>
      <select class="mode"><option value="constant">constant</option><option value="draw">drawn curve</option><option value="csv">CSV curve</option></select>
      <span class="value"></span></div>
    <div class="constant"><input type="range" class="slider" data-channel="${escape(channel.name)}" min="${low - 0.25 * span}" max="${high + 0.25 * span}" step="${span / 200}" value="${qs['50'] ?? (low + high) / 2}" style="width:100%">
      <div class="ticks">${marked.map((q) => `<span style="left:${(100 * (qs[q] - low + 0.25 * span)) / (1.5 * span)}%" title="${qs[q]}">| ${q}%</span>`).join('')}</div>
      <small>training ${marked.map((q) => `${q}%: ${qs[q].toPrecision(3)}`).join(', ')}</small></div>
    <div class="draw" hidden><canvas class="curve" width="700" height="90"></canvas><small>drag to draw the value over time</small></div>
    <div class="csv" hidden><input type="file" accept=".csv,text/csv"> <small>time,value rows (seconds, signal units)</small></div>`;
  const slider = box.querySelector('.slider');
  const shown = box.querySelector('.value');
  const canvas = box.querySelector('canvas');
  const curve = { low: low - 0.25 * span, high: high + 0.25 * span, values: new Array(100).fill(Number(slider.value)) };
  const set = (value) => { state.style[channel.name] = value; };
  const update = () => {
    shown.textContent = `${Number(slider.value).toPrecision(3)}`;
    set(Number(slider.value));
    live?.style({ [channel.name]: Number(slider.value) });  // a live stream follows the slider from its next frame
  };
  slider.addEventListener('input', update);
  update();
  canvas.redraw = () => {
    drawWaveform(canvas, state.speech?.waveform, '#dde');
    const g = canvas.getContext('2d');
    drawMarks(g, qs, curve.low, curve.high);
    drawLine(g, curve.values, curve.low, curve.high, '#d0542a');
  };
  const points = () => {
    const seconds = state.speech ? state.speech.seconds : 1;
    return curve.values.map((v, i) => [(i / (curve.values.length - 1)) * seconds, v]);
  };
  drawOn(canvas, (x, y) => {
    const i = Math.round(x * (curve.values.length - 1));
    curve.values[i] = curve.low + (1 - y) * (curve.high - curve.low);
    canvas.redraw();
    set(() => ({ points: points() }));  // timed over the speech chosen when Generate is pressed
  });
  box.querySelector('.mode').addEventListener('change', (e) => {
    const mode = e.target.value;
    for (const part of ['constant', 'draw', 'csv']) box.querySelector(`.${part}`).hidden = part !== mode;
    if (mode === 'constant') update();
    if (mode === 'draw') { curve.values.fill(Number(slider.value)); canvas.redraw(); set(() => ({ points: points() })); }
    if (mode === 'csv') set(undefined);
  });
  box.querySelector('.csv input').addEventListener('change', (e) => guarded(async () => {
    set(undefined);
    const uploaded = await postFile('/api/curves', e.target.files[0]);
    set({ curve: uploaded.id });
    shown.textContent = `${uploaded.name}: ${uploaded.rows.length} rows`;
  }));
  return box;
}

// Calls draw(x, y) (0..1 over the canvas) while the pointer is pressed and moving.
function drawOn(canvas, draw) {
  let down = false;
  const at = (e) => {
    const r = canvas.getBoundingClientRect();
    draw(Math.min(Math.max((e.clientX - r.left) / r.width, 0), 1), Math.min(Math.max((e.clientY - r.top) / r.height, 0), 1));
  };
  canvas.addEventListener('pointerdown', (e) => { down = true; canvas.setPointerCapture(e.pointerId); at(e); });
  canvas.addEventListener('pointermove', (e) => down && at(e));
  canvas.addEventListener('pointerup', () => { down = false; });
}

// -- root path: drawn on a floor plan (metres shown; BVH units sent, assumed cm) ----------------
const FLOOR_HALF_CM = 300;
let drawn = [];
function drawFloor() {
  const canvas = $('floor');
  const g = canvas.getContext('2d');
  const { width, height } = canvas;
  g.clearRect(0, 0, width, height);
  g.strokeStyle = '#ddd';
  for (let k = 0; k <= 6; k++) {
    g.beginPath(); g.moveTo((k / 6) * width, 0); g.lineTo((k / 6) * width, height); g.stroke();
    g.beginPath(); g.moveTo(0, (k / 6) * height); g.lineTo(width, (k / 6) * height); g.stroke();
  }
  g.fillStyle = '#999';
  g.fillText('1 m grid; the character starts at the centre, facing down (+z)', 4, 12);
  g.strokeStyle = '#2a7fd0';
  g.lineWidth = 2;
  g.beginPath();
  drawn.forEach(([x, y], i) => (i ? g.lineTo(x * width, y * height) : g.moveTo(x * width, y * height)));
  g.stroke();
}

drawOn($('floor'), (x, y) => {
  if (!drawn.length) drawn = [[0.5, 0.5]];
  drawn.push([x, y]);
  drawFloor();
  state.root = { points: rootPoints() };
});
$('floor').addEventListener('pointerdown', () => { drawn = []; });

// The drawn path as [time, x, z, heading] rows: time spread by arc length over the speech,
// heading (degrees about +y from +z) along the path.
function rootPoints() {
  const xz = drawn.map(([x, y]) => [(x - 0.5) * 2 * FLOOR_HALF_CM, (y - 0.5) * 2 * FLOOR_HALF_CM]);
  const lengths = [0];
  for (let i = 1; i < xz.length; i++) lengths.push(lengths[i - 1] + Math.hypot(xz[i][0] - xz[i - 1][0], xz[i][1] - xz[i - 1][1]));
  const total = lengths[lengths.length - 1] || 1;
  const seconds = state.speech ? state.speech.seconds : 1;
  let heading = 0;
  const rows = xz.map(([x, z], i) => {
    const next = xz[Math.min(i + 1, xz.length - 1)], prev = xz[Math.max(i - 1, 0)];
    if (Math.hypot(next[0] - prev[0], next[1] - prev[1]) > 1e-6) heading = (Math.atan2(next[0] - prev[0], next[1] - prev[1]) * 180) / Math.PI;
    return [(lengths[i] / total) * seconds, x, z, heading];
  });
  return rows.filter((row, i) => i === 0 || row[0] > rows[i - 1][0]);
}

// -- live: the microphone or the chosen speech, as if spoken, streamed to /api/live ----------
let live = null;

function liveStyle() {
  // the style the stream opens with: constant sliders as they are, drawn curves as drawn (from the stream's start)
  return Object.fromEntries(Object.entries(state.style).filter(([, v]) => v !== undefined)
    .map(([k, v]) => [k, typeof v === 'function' ? v() : v]));
}

async function startLive(source) {
  if (live) throw new Error('a live stream is running: stop it first');
  if (!state.model) throw new Error('no model');
  if (source.kind === 'wav' && !state.speech) throw new Error('choose or upload a speech WAV to play as if live');
  const open = { seed: Number($('seed').value), temperature: Number($('temperature').value), style: liveStyle() };
  if (state.model.root_control) open.root = state.root || { points: [[0, 0, 0, 0]] };  // no path drawn: standing in place
  audio.pause();
  state.generation = null;
  document.querySelectorAll('.generation').forEach((b) => b.classList.remove('loaded'));
  window.studio.plot = drawStylePlot($('plot'), null, [], 0, null);
  const stream = new LiveStream(state.model, open, {
    onSkeleton: (message) => { viewer.showLive(message); viewer.setLabels([`live · ${state.model.name}`]); },
    onFrame: (index, root, rotations) => {
      viewer.pose(root, rotations);
      $('time').textContent = `${(index / state.model.fps).toFixed(2)} s live`;
    },
    onStatus: (text) => { $('live-status').textContent = text; },
    onDone: (stats) => {
      live = null;
      liveButtons(false);
      const how = stats.close && stats.close.code === 1000 ? 'ended' : `closed (${stats.close?.code}): ${stats.error || stats.close?.reason || ''}`;
      $('live-status').textContent = `live stream ${how}; ${stats.frames} frames`;
      if (stats.error) showError(new Error(stats.error));
    },
  });
  live = stream;
  state.live = stream.stats;
  liveButtons(true);
  try {
    await stream.start(source.kind === 'wav' ? { kind: 'wav', url: `/api/speech/${state.speech.id}/audio` } : source);
  } catch (e) {
    stream.release();
    stream.socket?.close();
    live = null;
    liveButtons(false);
    throw e;
  }
}

function liveButtons(running) {
  $('live-mic').disabled = running;
  $('live-wav').disabled = running;
  $('live-stop').disabled = !running;
}

$('live-mic').addEventListener('click', () => guarded(() => startLive({ kind: 'mic' })));
$('live-wav').addEventListener('click', () => guarded(() => startLive({ kind: 'wav' })));
$('live-stop').addEventListener('click', () => guarded(async () => { await live?.stop(); }));

// -- generate -----------------------------------------------------------------------------------
$('generate').addEventListener('click', () => guarded(async () => {
  if (!state.speech) throw new Error('choose or upload a speech WAV first');
  const style = Object.fromEntries(Object.entries(state.style).filter(([, v]) => v !== undefined)
    .map(([k, v]) => [k, typeof v === 'function' ? v() : v]));
  const request = { model: state.model.id, speech: state.speech.id, takes: Number($('takes').value),
    seed: Number($('seed').value), temperature: Number($('temperature').value), style };
  if (state.model.root_control && !state.root) throw new Error('this model walks a path: draw a path on the floor plan first');
  if (state.model.root_control) request.root = state.root;
  $('generate').disabled = true;
  $('progress').hidden = false;
  try {
    const result = await waitJob(await postJSON('/api/generate', request), (s) => {
      $('progress').value = s.progress;
      $('status').textContent = s.status === 'queued' ? `queued: ${s.place} ahead` : s.status === 'running' ? `generating ${Math.round(100 * s.progress)} %` : s.status;
    });
    await loadGenerations();
    await loadGeneration(result.generation);
  } finally {
    $('generate').disabled = false;
    $('progress').hidden = true;
  }
}));

// A style value as people read it: 3 significant digits (29.1929242326617 -> 29.2).
function roundValue(v) {
  return typeof v === 'number' ? String(Number(v.toPrecision(3))) : String(v);
}

async function loadGenerations() {
  state.generations = await get('/api/generations');
  $('generations').innerHTML = '';
  for (const g of [...state.generations].reverse()) {
    const box = document.createElement('div');
    box.className = `generation${state.generation?.id === g.id ? ' loaded' : ''}`;
    box.dataset.id = g.id;
    const style = Object.entries(g.style).map(([k, v]) => `${k}=${typeof v === 'object' ? 'curve' : roundValue(v)}`).join(' ') || 'style at 50%';
    box.innerHTML = `<div><button class="load">Watch</button> ${escape(g.created)} · ${escape(g.speech_name)} · ${escape(g.model_name)}</div>
      <div><small>seed ${g.seed}, temperature ${g.temperature}, ${escape(style)}</small></div>
      <div>${Array.from({ length: g.takes }, (_, i) => `take ${i}: <a class="bvh" href="/api/generations/${g.id}/takes/${i}.bvh" download>BVH</a>
        <a class="glb" href="/api/generations/${g.id}/takes/${i}.glb" download title="glTF 2.0 binary: skeleton, animation, capsule mesh (Blender, Unity, Unreal, Godot, three.js)">glTF</a>
        <button class="mp4" data-take="${i}">MP4</button>`).join(' · ')}</div>`;
    box.querySelector('.load').addEventListener('click', () => guarded(() => loadGeneration(g.id)));
    box.querySelectorAll('.mp4').forEach((b) => b.addEventListener('click', () => guarded(() => makeVideo(g.id, b))));
    $('generations').appendChild(box);
  }
}

async function makeVideo(id, button) {
  const url = `/api/generations/${id}/takes/${button.dataset.take}.mp4`;
  button.disabled = true;
  try {
    await waitJob(await postJSON(url, {}), (s) => { button.textContent = s.status === 'queued' ? `MP4 (${s.place} ahead)` : 'MP4 …'; }, 500);
    button.outerHTML = `<a href="${url}" download>MP4</a>`;
  } finally { button.disabled = false; button.textContent = 'MP4'; }
}

async function loadGeneration(id) {
  if (live) await live.stop();
  const generation = await get(`/api/generations/${id}`);
  const texts = await Promise.all(Array.from({ length: generation.takes }, (_, i) => fetch(`/api/generations/${id}/takes/${i}.bvh`).then((r) => r.text())));
  if (state.model?.id !== generation.model && state.models.some((m) => m.id === generation.model)) {
    $('model').value = generation.model;  // the model, speech and waveform panels show what this generation used
    selectModel(generation.model);
  }
  if (state.speech?.id !== generation.speech) await useSpeech({ id: generation.speech }).catch(() => {});
  viewer.show(texts);
  state.generation = generation;
  audio.src = `/api/speech/${generation.speech}/audio`;
  $('scrub').max = generation.seconds;
  $('loop-start').value = 0;
  $('loop-end').value = generation.seconds.toFixed(2);
  viewer.setLabels(Array.from({ length: generation.takes }, (_, i) => `take ${i} · seed ${generation.seed + i}`));
  document.querySelectorAll('.generation').forEach((b) => b.classList.toggle('loaded', b.dataset.id === id));
  seek(0);
}

// -- timeline: the audio is the clock ---------------------------------------------------------
function seek(t) {
  audio.currentTime = t;
  show(t);
}

function show(t) {
  viewer.setTime(t);
  $('scrub').value = t;
  $('time').textContent = `${t.toFixed(2)} s`;
  const loop = $('loop').checked ? [Number($('loop-start').value), Number($('loop-end').value)] : null;
  window.studio.plot = drawStylePlot($('plot'), state.generation, state.model?.style || [], t, loop);
}

function tick() {
  if (!audio.paused) {
    let t = audio.currentTime;
    if ($('loop').checked && t >= Number($('loop-end').value)) {
      t = Number($('loop-start').value);
      audio.currentTime = t;
    }
    show(t);
  }
  requestAnimationFrame(tick);
}

$('play').addEventListener('click', () => guarded(async () => {
  if (!state.generation) throw new Error('generate takes (or pick a generation) first');
  if (audio.paused) {
    if ($('loop').checked && (audio.currentTime < Number($('loop-start').value) || audio.currentTime >= Number($('loop-end').value))) {
      audio.currentTime = Number($('loop-start').value);
    }
    await audio.play();
  } else audio.pause();
}));
audio.addEventListener('play', () => { $('play').textContent = 'Pause'; });
audio.addEventListener('pause', () => { $('play').textContent = 'Play'; show(audio.currentTime); });
$('scrub').addEventListener('input', () => seek(Number($('scrub').value)));
$('loop').addEventListener('change', () => show(audio.currentTime));
$('model').addEventListener('change', () => selectModel($('model').value));
new ResizeObserver(() => show(audio.currentTime)).observe($('plot'));  // the plot keeps its text size at any width

function escape(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]);
}

window.studio = { state, viewer, audio, seek, loadGeneration, ready: false, stopLive: () => live?.stop() };
guarded(async () => {
  await loadModels();
  await loadSpeechList();
  await loadGenerations();
  const last = state.generations[state.generations.length - 1];
  if (last) await loadGeneration(last.id);  // reopening shows the latest generation
  if (viewer.error) showError(new Error(viewer.error));
}).finally(() => { window.studio.ready = true; requestAnimationFrame(tick); });
