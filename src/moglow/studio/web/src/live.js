// The live view: speech as it is spoken (the microphone, or a WAV played as if live) streamed
// to the studio's WebSocket at /api/live (moglow serve's protocol, docs/serve.md); each pose
// frame that comes back is handed to onFrame. The audio is captured by an AudioWorklet at the
// model's sample rate where the browser allows it (else at the context's rate: the server
// resamples) and sent as float32 PCM in 50 ms messages. A WAV played as if live is heard
// `latency_seconds` late, so that what one hears and the gestures one sees are in sync.

const CHUNK_SECONDS = 0.05;
const TAP = `class MoglowTap extends AudioWorkletProcessor {
  process(inputs) { const channel = inputs[0] && inputs[0][0]; if (channel) this.port.postMessage(channel.slice(0)); return true; }
}
registerProcessor('moglow-tap', MoglowTap);`;

export class LiveStream {
  // model: an /api/models entry; open: the open message's settings (seed, temperature, style, root);
  // handlers: onSkeleton(message), onFrame(index, root [3], rotations Float32Array J*4), onStatus(text), onDone(stats)
  constructor(model, open, handlers) {
    this.model = model;
    this.open = open;
    this.handlers = handlers;
    this.stats = { frames: 0, arrivals: [], indices: [], sentSeconds: 0, styles: 0, ended: null, close: null, error: null, skeleton: null };
    this.pending = [];
    this.pendingLength = 0;
    this.stopping = false;
  }

  // Start streaming from source: {kind: 'mic'} or {kind: 'wav', url}.
  async start(source) {
    this.context = await makeContext(this.model.sample_rate);
    const url = URL.createObjectURL(new Blob([TAP], { type: 'application/javascript' }));
    await this.context.audioWorklet.addModule(url);
    URL.revokeObjectURL(url);
    this.tap = new AudioWorkletNode(this.context, 'moglow-tap', { numberOfOutputs: 1, outputChannelCount: [1] });
    const silent = this.context.createGain();
    silent.gain.value = 0;
    this.tap.connect(silent).connect(this.context.destination);  // keeps the tap pulled by the graph
    this.tap.port.onmessage = (e) => this.capture(e.data);
    if (source.kind === 'wav') {
      const data = await (await fetch(source.url)).arrayBuffer();
      this.buffer = await this.context.decodeAudioData(data);
    } else {
      this.media = await navigator.mediaDevices.getUserMedia({ audio: { echoCancellation: false, noiseSuppression: false, autoGainControl: false, channelCount: 1 } });
    }
    await this.connect();
    if (this.buffer) {
      this.input = this.context.createBufferSource();
      this.input.buffer = this.buffer;
      this.delay = this.context.createDelay(Math.max(1, this.latency + 0.5));
      this.delay.delayTime.value = this.latency;
      this.input.connect(this.delay).connect(this.context.destination);  // heard in sync with the gestures
      this.input.onended = () => this.stop();
      this.input.connect(this.tap);
      this.input.start();
    } else {
      this.input = this.context.createMediaStreamSource(this.media);
      this.input.connect(this.tap);
    }
    await this.context.resume();
    this.handlers.onStatus?.(`live: ${source.kind === 'wav' ? 'playing the speech as if spoken' : 'listening to the microphone'} (${this.context.sampleRate} Hz, gestures ${this.latency.toFixed(2)} s behind)`);
  }

  // Open the socket, send the open message and wait for the skeleton.
  connect() {
    const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
    this.socket = new WebSocket(`${scheme}://${location.host}/api/live`);
    this.socket.binaryType = 'arraybuffer';
    this.finished = new Promise((resolve) => { this.onFinished = resolve; });
    return new Promise((resolve, reject) => {
      this.socket.onopen = () => this.socket.send(JSON.stringify({
        type: 'open', checkpoint: this.model.id, sample_rate: this.context.sampleRate, encoding: 'float32', frames: 'binary', ...this.open,
      }));
      this.socket.onmessage = (e) => {
        if (typeof e.data !== 'string') { this.frame(e.data); return; }
        const message = JSON.parse(e.data);
        if (message.type === 'skeleton') {
          this.stats.skeleton = message;
          this.joints = message.joints.length;
          this.latency = message.latency_seconds;
          this.handlers.onSkeleton?.(message);
          resolve();
        } else if (message.type === 'end') this.stats.ended = message;
        else if (message.type === 'error') { this.stats.error = message.message; reject(new Error(message.message)); }
      };
      this.socket.onclose = (e) => {
        this.stats.close = { code: e.code, reason: e.reason, clean: e.wasClean };
        reject(new Error(`the live stream closed (${e.code}) ${e.reason}`));
        this.release();
        this.onFinished(this.stats);
        this.handlers.onDone?.(this.stats);
      };
    });
  }

  frame(data) {
    const view = new DataView(data);
    const index = view.getUint32(0, true);
    const values = new Float32Array(data, 4);
    this.stats.frames += 1;
    this.stats.arrivals.push(performance.now());
    this.stats.indices.push(index);
    this.handlers.onFrame?.(index, values.subarray(0, 3), values.subarray(3, 3 + 4 * this.joints));
  }

  // Samples from the tap: sent in CHUNK_SECONDS messages.
  capture(samples) {
    if (this.stopping || this.socket?.readyState !== WebSocket.OPEN) return;
    this.pending.push(samples);
    this.pendingLength += samples.length;
    if (this.pendingLength >= CHUNK_SECONDS * this.context.sampleRate) this.flush();
  }

  flush() {
    if (!this.pendingLength) return;
    const chunk = new Float32Array(this.pendingLength);
    let at = 0;
    for (const part of this.pending) { chunk.set(part, at); at += part.length; }
    this.pending = [];
    this.pendingLength = 0;
    this.stats.sentSeconds += chunk.length / this.context.sampleRate;
    this.socket.send(chunk.buffer);
  }

  // Live style values {channel: value} from the next frame (ramped over ramp seconds).
  style(values, ramp = 0.3) {
    if (this.socket?.readyState !== WebSocket.OPEN || this.stopping) return;
    this.socket.send(JSON.stringify({ type: 'style', style: values, ramp_seconds: ramp }));
    this.stats.styles += 1;
  }

  // End the speech: the last audio, the end message; resolves with the stats once the server has closed.
  async stop() {
    if (this.stopping) return this.finished;
    this.stopping = true;
    this.stopCapture();
    if (this.socket?.readyState === WebSocket.OPEN) {
      this.flush();
      this.socket.send(JSON.stringify({ type: 'end' }));
    }
    return this.finished;
  }

  stopCapture() {
    if (this.input) { try { this.input.onended = null; if (this.buffer) this.input.stop(); } catch { /* not started */ } this.input.disconnect(); }
    this.media?.getTracks().forEach((t) => t.stop());
    if (this.buffer && this.delay) setTimeout(() => this.delay.disconnect(), 1000 * (this.latency + 0.2));  // the delayed tail is still heard
  }

  release() {
    this.stopping = true;
    this.stopCapture();
    const context = this.context;
    if (context) setTimeout(() => context.close().catch(() => {}), 1000 * ((this.latency || 0) + 0.3));
  }
}

// An AudioContext at the model's rate (the browser resamples the microphone) or, where that is refused, the default rate.
async function makeContext(rate) {
  try {
    return new AudioContext({ sampleRate: rate });
  } catch {
    return new AudioContext();
  }
}
