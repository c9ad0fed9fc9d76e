// pastel's 4D viewer, its data: the Gaussians of report_files/viewer-data.js decoded (viewer.py's
// dequantise, in the same float32 steps), the dynamic ones moved to a frame, and the depth order of a camera.
// viewer.js draws what this gives.
"use strict";
window.PastelScene = function (meta, base64) {
  // ---- decoding (viewer.py's dequantise, in the same float32 steps) ----
  const bytes = Uint8Array.from(atob(base64), (c) => c.charCodeAt(0));
  const TYPES = {uint8: Uint8Array, int8: Int8Array, uint16: Uint16Array, float32: Float32Array,
                 float64: Float64Array};
  function section(name) {
    const s = meta.sections[name];
    const n = s.shape.reduce((a, b) => a * b, 1);
    return new TYPES[s.dtype](bytes.buffer, s.offset, n);
  }
  const f32 = Math.fround;
  function decodeSet(prefix) {
    const r = meta.ranges[prefix], n = meta.counts[prefix];
    const pos = section(prefix + "_position"), ls = section(prefix + "_log_scale");
    const q8 = section(prefix + "_quat"), rgba8 = section(prefix + "_rgba");
    const means = new Float32Array(3 * n), scales = new Float32Array(3 * n), quats = new Float32Array(4 * n);
    const colors = new Float32Array(3 * n), opacities = new Float32Array(n);
    const lo = r.position_lo.map(f32), hi = r.position_hi.map(f32);
    const span = [0, 1, 2].map((a) => f32(hi[a] - lo[a]));
    const slo = f32(r.log_scale_lo), sspan = f32(f32(r.log_scale_hi) - slo);
    for (let i = 0; i < n; i++) {
      for (let a = 0; a < 3; a++) {
        means[3 * i + a] = f32(lo[a] + f32(f32(pos[3 * i + a] / 65535) * span[a]));
        scales[3 * i + a] = Math.exp(f32(slo + f32(f32(ls[3 * i + a] / 255) * sspan)));
        colors[3 * i + a] = f32(rgba8[4 * i + a] / 255);
      }
      opacities[i] = f32(rgba8[4 * i + 3] / 255);
      const w = q8[4 * i], x = q8[4 * i + 1], y = q8[4 * i + 2], z = q8[4 * i + 3];
      const norm = Math.max(Math.hypot(w, x, y, z), 1e-12);
      quats.set([w / norm, x / norm, y / norm, z / norm], 4 * i);
    }
    return {n, means, scales, quats, colors, opacities, cov: covariances(n, quats, scales)};
  }
  function rotation(q, i) {  // rows of the rotation of unit quaternion (w, x, y, z)
    const w = q[4 * i], x = q[4 * i + 1], y = q[4 * i + 2], z = q[4 * i + 3];
    return [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)];
  }
  function covariances(n, quats, scales) {  // (R S)(R S)^T as xx xy xz yy yz zz
    const cov = new Float32Array(6 * n);
    for (let i = 0; i < n; i++) {
      const R = rotation(quats, i), s = [scales[3 * i], scales[3 * i + 1], scales[3 * i + 2]];
      const M = R.map((v, k) => v * s[k % 3]);
      const dot = (a, b) => M[3 * a] * M[3 * b] + M[3 * a + 1] * M[3 * b + 1] + M[3 * a + 2] * M[3 * b + 2];
      cov.set([dot(0, 0), dot(0, 1), dot(0, 2), dot(1, 1), dot(1, 2), dot(2, 2)], 6 * i);
    }
    return cov;
  }
  const staticSet = decodeSet("static"), dynamicSet = decodeSet("dynamic");
  const K = meta.counts.bases, T = meta.counts.frames;
  const weights8 = section("motion_weights"), rot6d = section("basis_rot6d"), transl = section("basis_translations");
  const weights = new Float32Array(dynamicSet.n * K);
  for (let i = 0; i < dynamicSet.n; i++) {
    let sum = 0;
    for (let k = 0; k < K; k++) sum += f32(weights8[i * K + k] / 255);
    for (let k = 0; k < K; k++) weights[i * K + k] = f32(weights8[i * K + k] / 255) / Math.max(f32(sum), 1e-12);
  }
  const N = staticSet.n + dynamicSet.n;

  // ---- the scene at a frame ----
  const centres = new Float32Array(3 * N), covs = new Float32Array(6 * N), rgba = new Uint8Array(4 * N);
  centres.set(staticSet.means); covs.set(staticSet.cov);
  for (const [set, start] of [[staticSet, 0], [dynamicSet, staticSet.n]]) {
    for (let i = 0; i < set.n; i++) {
      for (let a = 0; a < 3; a++) rgba[4 * (start + i) + a] = Math.round(set.colors[3 * i + a] * 255);
      rgba[4 * (start + i) + 3] = Math.round(set.opacities[i] * 255);
    }
  }
  let placedFrame = null;
  function place(frame) {  // dynamic centres and covariances at a (fractional) frame position
    if (placedFrame === frame) return;
    placedFrame = frame;
    const lo = Math.floor(frame), frac = frame - lo, hi = Math.min(lo + 1, T - 1);
    const basisR = new Float32Array(6 * K), basisP = new Float32Array(3 * K);
    for (let k = 0; k < K; k++) {
      for (let c = 0; c < 6; c++) {
        const a = rot6d[(k * T + lo) * 6 + c], b = rot6d[(k * T + hi) * 6 + c];
        basisR[6 * k + c] = frac === 0 ? a : a + frac * (b - a);
      }
      for (let c = 0; c < 3; c++) {
        const a = transl[(k * T + lo) * 3 + c], b = transl[(k * T + hi) * 3 + c];
        basisP[3 * k + c] = frac === 0 ? a : a + frac * (b - a);
      }
    }
    const d = dynamicSet, r6 = new Float64Array(6), p = new Float64Array(3);
    for (let i = 0; i < d.n; i++) {
      r6.fill(0); p.fill(0);
      for (let k = 0; k < K; k++) {
        const w = weights[i * K + k];
        for (let c = 0; c < 6; c++) r6[c] += w * basisR[6 * k + c];
        for (let c = 0; c < 3; c++) p[c] += w * basisP[3 * k + c];
      }
      const n1 = Math.hypot(r6[0], r6[1], r6[2]);
      const b1 = [r6[0] / n1, r6[1] / n1, r6[2] / n1];
      const dp = b1[0] * r6[3] + b1[1] * r6[4] + b1[2] * r6[5];
      const a2 = [r6[3] - dp * b1[0], r6[4] - dp * b1[1], r6[5] - dp * b1[2]];
      const n2 = Math.hypot(a2[0], a2[1], a2[2]);
      const b2 = [a2[0] / n2, a2[1] / n2, a2[2] / n2];
      const b3 = [b1[1] * b2[2] - b1[2] * b2[1], b1[2] * b2[0] - b1[0] * b2[2], b1[0] * b2[1] - b1[1] * b2[0]];
      const R = [b1, b2, b3], m = d.means.subarray(3 * i, 3 * i + 3), j = staticSet.n + i;
      for (let a = 0; a < 3; a++) centres[3 * j + a] = R[a][0] * m[0] + R[a][1] * m[1] + R[a][2] * m[2] + p[a];
      const c = d.cov.subarray(6 * i, 6 * i + 6);
      const S = [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]];
      const RS = R.map((row) => [0, 1, 2].map((b) => row[0] * S[0][b] + row[1] * S[1][b] + row[2] * S[2][b]));
      const out = (a, b) => RS[a][0] * R[b][0] + RS[a][1] * R[b][1] + RS[a][2] * R[b][2];
      covs.set([out(0, 0), out(0, 1), out(0, 2), out(1, 1), out(1, 2), out(2, 2)], 6 * j);
    }
  }

  // ---- depth order: a stable LSD radix sort of the float bits, two 16-bit passes ----
  const keys = new Uint32Array(N), keysB = new Uint32Array(N), order = new Uint32Array(N), orderB = new Uint32Array(N);
  const depthBits = new Float32Array(1), depthWord = new Uint32Array(depthBits.buffer);
  const counts = new Uint32Array(65536);
  function sortByDepth(view) {
    for (let i = 0; i < N; i++) {
      depthBits[0] = view[8] * centres[3 * i] + view[9] * centres[3 * i + 1] + view[10] * centres[3 * i + 2] + view[11];
      const u = depthWord[0];
      keys[i] = (u & 0x80000000) ? ~u >>> 0 : (u | 0x80000000) >>> 0;  // unsigned order = the floats' order
      order[i] = i;
    }
    let srcK = keys, srcO = order, dstK = keysB, dstO = orderB;
    for (const shift of [0, 16]) {
      counts.fill(0);
      for (let i = 0; i < N; i++) counts[(srcK[i] >>> shift) & 0xffff]++;
      let sum = 0;
      for (let b = 0; b < 65536; b++) { const c = counts[b]; counts[b] = sum; sum += c; }
      for (let i = 0; i < N; i++) {
        const at = counts[(srcK[i] >>> shift) & 0xffff]++;
        dstK[at] = srcK[i]; dstO[at] = srcO[i];
      }
      [srcK, dstK, srcO, dstO] = [dstK, srcK, dstO, srcO];
    }
    return srcO;  // front to back, ties in index order
  }

  return {N, T, K, section, staticSet, dynamicSet, weights, centres, covs, rgba, place, sortByDepth};
};
