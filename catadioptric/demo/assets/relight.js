// Live relighting of the basis series (catadioptric report): light transport is linear,
// so the image under any pattern L = Σ w_j L_j is Σ w_j g_j (eq. 11) — no renderer at
// view time. Data (JSON in <script id="relight-data">): the m basis images as float16
// (base64, image-major), the fitted FDA/PCA loadings, the projector raster of the caps
// through Φ (cap index and coverage per pixel). Test hooks: window.relight.
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("relight-data").textContent);
  const W = D.width, H = D.height, M = D.m, N = W * H;

  function b64bytes(s) {
    const bin = atob(s), out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  function half2float(h) {  // IEEE 754 binary16 → float
    const s = (h & 0x8000) ? -1 : 1, e = (h >> 10) & 0x1f, f = h & 0x3ff;
    if (e === 0) return s * Math.pow(2, -14) * (f / 1024);
    if (e === 31) return f ? NaN : s * Infinity;
    return s * Math.pow(2, e - 15) * (1 + f / 1024);
  }
  const raw = new Uint16Array(b64bytes(D.series_f16).buffer);
  const G = new Float32Array(raw.length);  // G[j*N + p]: basis image j, pixel p
  for (let i = 0; i < raw.length; i++) G[i] = half2float(raw[i]);
  const capIdx = b64bytes(D.raster_cap), capCov = b64bytes(D.raster_cov);
  const R = D.raster_size;
  const patterns = D.patterns;  // [{name, weights[m]}], normalised to max |w| = 1
  const coef = new Float64Array(patterns.length);
  const picked = new Float64Array(M);  // caps picked on the hemisphere (±1)

  function weights() {
    const w = new Float64Array(M);
    for (let k = 0; k < patterns.length; k++)
      for (let j = 0; j < M; j++) w[j] += coef[k] * patterns[k].weights[j];
    for (let j = 0; j < M; j++) w[j] += picked[j];
    return w;
  }
  function combine(w, sign) {  // Σ w_j g_j over the parts of the given sign (0: all)
    const out = new Float64Array(N);
    for (let j = 0; j < M; j++) {
      let c = w[j];
      if (sign > 0) c = Math.max(c, 0); else if (sign < 0) c = Math.max(-c, 0);
      if (c === 0) continue;
      const base = j * N;
      for (let p = 0; p < N; p++) out[p] += c * G[base + p];
    }
    return out;
  }
  function draw(canvas, img, lo, hi) {
    const ctx = canvas.getContext("2d"), im = ctx.createImageData(W, H);
    const span = (hi - lo) || 1;
    for (let p = 0; p < N; p++) {
      const v = Math.max(0, Math.min(255, Math.round(255 * (img[p] - lo) / span)));
      im.data[4 * p] = im.data[4 * p + 1] = im.data[4 * p + 2] = v;
      im.data[4 * p + 3] = 255;
    }
    ctx.putImageData(im, 0, 0);
  }
  function range(img) {
    const s = Array.from(img).sort((a, b) => a - b);
    return [s[Math.floor(0.005 * (s.length - 1))], s[Math.ceil(0.995 * (s.length - 1))]];
  }
  function drawProjector(canvas, w) {
    const ctx = canvas.getContext("2d"), im = ctx.createImageData(R, R);
    let peak = 0;
    for (let j = 0; j < M; j++) peak = Math.max(peak, Math.abs(w[j]));
    peak = peak || 1;
    for (let r = 0; r < R; r++) for (let c = 0; c < R; c++) {
      const src = (R - 1 - r) * R + c;  // rows along +y: flip so that +y is up
      const dst = 4 * (r * R + c), j = capIdx[src];
      let red = 0, green = 0;
      if (j !== 255) {
        const v = w[j] / peak * capCov[src] / 255;
        if (v > 0) red = v; else green = -v;
      }
      im.data[dst] = Math.round(255 * red);
      im.data[dst + 1] = Math.round(255 * green);
      im.data[dst + 2] = 0;
      im.data[dst + 3] = 255;
    }
    ctx.putImageData(im, 0, 0);
  }
  let last = null;
  function update() {
    const w = weights();
    const score = combine(w, 0), pos = combine(w, 1), neg = combine(w, -1);
    const [lo, hi] = range(score);
    draw(document.getElementById("rl-score"), score, lo, hi);
    const top = Math.max(range(pos)[1], range(neg)[1]);
    draw(document.getElementById("rl-pos"), pos, 0, top);
    draw(document.getElementById("rl-neg"), neg, 0, top);
    drawProjector(document.getElementById("rl-projector"), w);
    document.getElementById("rl-readout").textContent =
      patterns.map((p, k) => `${p.name} ${coef[k].toFixed(2)}`).join(" · ") +
      ` · picked caps ${Array.from(picked).filter(v => v !== 0).length}`;
    last = {weights: Array.from(w), score: Array.from(score)};
  }
  const box = document.getElementById("rl-sliders");
  patterns.forEach((p, k) => {
    const label = document.createElement("label");
    label.textContent = p.name + " ";
    const s = document.createElement("input");
    Object.assign(s, {type: "range", min: -1, max: 1, step: 0.01, value: k === 0 ? 1 : 0,
                      id: "rl-slider-" + k});
    coef[k] = k === 0 ? 1 : 0;
    s.addEventListener("input", () => { coef[k] = parseFloat(s.value); update(); });
    label.appendChild(s);
    box.appendChild(label);
  });
  document.getElementById("rl-projector").addEventListener("click", (ev) => {
    const cv = ev.target, rect = cv.getBoundingClientRect();
    const c = Math.floor((ev.clientX - rect.left) / rect.width * R);
    const r = Math.floor((ev.clientY - rect.top) / rect.height * R);
    const j = capIdx[(R - 1 - r) * R + c];
    if (j === 255) return;
    picked[j] = picked[j] === 0 ? 1 : (picked[j] > 0 ? -1 : 0);  // +1 → −1 → off
    update();
  });
  document.getElementById("rl-reset").addEventListener("click", () => {
    picked.fill(0);
    patterns.forEach((p, k) => {
      coef[k] = k === 0 ? 1 : 0;
      document.getElementById("rl-slider-" + k).value = coef[k];
    });
    update();
  });
  update();
  window.relight = {
    setCoefficient(k, v) {
      const s = document.getElementById("rl-slider-" + k);
      s.value = v;
      s.dispatchEvent(new Event("input"));
    },
    pickCap(j, v) { picked[j] = v; update(); },
    state() { return last; },
    ready: true,
  };
})();
