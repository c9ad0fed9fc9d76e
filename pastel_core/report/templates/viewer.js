// pastel's 4D viewer: the refined scene of report_files/viewer-data.js in WebGL2, offline.
//
// The splats follow the rules of pastel's rasterizer (docs/rasterizer.md): covariance (R S)(R S)^T, the
// pinhole Jacobian with x/z and y/z clamped to 1.3x the half field of view, 0.3 added to the 2D covariance,
// per-axis extents ceil(min(3.33, sqrt(2 ln(255 o))) sqrt(Sigma_2D diagonal)), alpha = min(0.999, o exp(-sigma))
// skipped below 1/255, in camera-z order of the centres. The GPU blends back to front ("over") into a
// half-float target where the browser can render to one, which is front-to-back compositing without its stop
// at T < 1e-4. Dynamic Gaussians move as the motion bases say (6D rotations and translations blended by each
// Gaussian's weights, then Gram-Schmidt), between two frames with the bases interpolated linearly.
// viewer-scene.js decodes and moves the Gaussians; window.pastelViewer is the page's API (the browser tests
// drive it).
"use strict";
(function () {
  const NEAR = 0.01;
  const DISPLAY_WIDTH = 720, DISPLAY_HEIGHT = 540;
  const root = document.getElementById("viewer");
  const data = window.PASTEL_VIEWER;
  const message = document.getElementById("viewer-message");
  if (!root || !data || !window.PastelScene) return;
  const canvas = document.getElementById("viewer-canvas");
  const gl = canvas.getContext("webgl2", {alpha: false, antialias: false, preserveDrawingBuffer: true});
  if (!gl) {
    message.textContent = "This browser has no WebGL2, so the 4D viewer cannot run: still renders of the scene are shown instead.";
    root.dataset.state = "no-webgl";
    return;
  }
  const meta = data.meta;

  const {N, T, K, section, staticSet, dynamicSet, weights, centres, covs, rgba, place, sortByDepth} =
    window.PastelScene(meta, data.buffer);

  // ---- GL ----
  function program(vs, fs) {
    const p = gl.createProgram();
    for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
      const s = gl.createShader(type);
      gl.shaderSource(s, src); gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      gl.attachShader(p, s);
    }
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    const u = {};
    for (let i = 0; i < gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS); i++) {
      const name = gl.getActiveUniform(p, i).name;
      u[name] = gl.getUniformLocation(p, name);
    }
    return {p, u};
  }
  const HEAD = "#version 300 es\nprecision highp float;\nprecision highp int;\n";
  const PIXEL = "vec2 pixel() { return vec2(gl_FragCoord.x - 0.5, u_size.y - gl_FragCoord.y - 0.5); }\n";
  const splats = program(HEAD + `
uniform mat4 u_view; uniform vec4 u_K; uniform vec2 u_size;
layout(location = 0) in vec3 a_centre; layout(location = 1) in vec3 a_covA;
layout(location = 2) in vec3 a_covB; layout(location = 3) in vec4 a_rgba;
flat out vec2 v_mean; flat out vec3 v_conic; flat out vec4 v_rgba;
void main() {
  gl_Position = vec4(0.0, 0.0, 2.0, 1.0);
  vec4 pc = u_view * vec4(a_centre, 1.0);
  float o = a_rgba.a;
  if (pc.z <= ${NEAR} || o < 1.0 / 255.0) return;
  mat3 R = mat3(u_view);
  mat3 S = mat3(a_covA.x, a_covA.y, a_covA.z, a_covA.y, a_covB.x, a_covB.y, a_covA.z, a_covB.y, a_covB.z);
  mat3 C = R * S * transpose(R);
  float fx = u_K.x, fy = u_K.y, cx = u_K.z, cy = u_K.w, W = u_size.x, H = u_size.y, z = pc.z;
  float tanx = W / (2.0 * fx), tany = H / (2.0 * fy);
  float tx = clamp(pc.x / z, -((cx + 0.5) / fx + 0.3 * tanx), (W - cx - 0.5) / fx + 0.3 * tanx) * z;
  float ty = clamp(pc.y / z, -((cy + 0.5) / fy + 0.3 * tany), (H - cy - 0.5) / fy + 0.3 * tany) * z;
  vec3 j0 = vec3(fx / z, 0.0, -fx * tx / (z * z)), j1 = vec3(0.0, fy / z, -fy * ty / (z * z));
  float sxx = dot(j0, C * j0) + 0.3, sxy = dot(j0, C * j1), syy = dot(j1, C * j1) + 0.3;
  float det = sxx * syy - sxy * sxy;
  if (det <= 0.0) return;
  vec2 mean = vec2(fx * pc.x / z + cx, fy * pc.y / z + cy);
  float ext = min(3.33, sqrt(2.0 * log(max(255.0 * o, 1.0))));
  vec2 r = ceil(ext * sqrt(vec2(sxx, syy)));
  if (r.x <= 0.0 || r.y <= 0.0 || mean.x + r.x <= -0.5 || mean.x - r.x >= W - 0.5 || mean.y + r.y <= -0.5
      || mean.y - r.y >= H - 0.5) return;
  vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1)) * 2.0 - 1.0;
  vec2 pix = mean + corner * (r + 0.5);  // half a pixel more: alpha is below 1/255 outside the box
  gl_Position = vec4(2.0 * (pix.x + 0.5) / W - 1.0, 1.0 - 2.0 * (pix.y + 0.5) / H, 0.0, 1.0);
  v_mean = mean; v_conic = vec3(syy, -sxy, sxx) / det; v_rgba = a_rgba;
}`, HEAD + `
uniform vec2 u_size;
flat in vec2 v_mean; flat in vec3 v_conic; flat in vec4 v_rgba;
out vec4 color;
${PIXEL}
void main() {
  vec2 d = pixel() - v_mean;
  float sigma = 0.5 * (v_conic.x * d.x * d.x + v_conic.z * d.y * d.y) + v_conic.y * d.x * d.y;
  float alpha = min(0.999, v_rgba.a * exp(-sigma));
  if (sigma < 0.0 || alpha < 1.0 / 255.0) discard;
  color = vec4(v_rgba.rgb * alpha, alpha);
}`);
  const FULL = HEAD + "void main() { gl_Position = vec4(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0, 0.0, 1.0); }";
  const background = program(FULL, HEAD + `
uniform mat4 u_view; uniform vec4 u_K; uniform vec2 u_size; uniform mat4 u_pano; uniform float u_radius;
uniform sampler2D u_panorama;
out vec4 color;
${PIXEL}
void main() {
  vec2 uv = pixel();
  mat3 R = mat3(u_view), P = mat3(u_pano);
  vec3 ray = vec3((uv.x - u_K.z) / u_K.x, (uv.y - u_K.w) / u_K.y, 1.0);
  vec3 dir = normalize(P * (transpose(R) * ray));
  vec3 origin = P * (-(transpose(R) * u_view[3].xyz)) + u_pano[3].xyz;
  float od = dot(dir, origin);
  float s = -od + sqrt(max(od * od - dot(origin, origin) + u_radius * u_radius, 0.0));
  vec3 p = origin + max(s, 0.0) * dir;
  ivec2 size = textureSize(u_panorama, 0);
  float theta = atan(p.y, p.x), phi = atan(p.z, length(p.xy));
  int col = int(floor((theta / 6.283185307179586 + 0.5) * float(size.x))) % size.x;
  col = col < 0 ? col + size.x : col;
  int row = clamp(int(floor((0.5 - phi / 3.141592653589793) * float(size.y))), 0, size.y - 1);
  color = vec4(texelFetch(u_panorama, ivec2(col, row), 0).rgb, 1.0);
}`);
  const present = program(FULL, HEAD + `
uniform sampler2D u_image; out vec4 color;
void main() { color = vec4(texelFetch(u_image, ivec2(gl_FragCoord.xy), 0).rgb, 1.0); }`);
  const lines = program(HEAD + `
uniform mat4 u_view; uniform vec4 u_K; uniform vec2 u_size;
layout(location = 0) in vec3 a_point; layout(location = 1) in vec3 a_colour;
out vec3 v_colour;
void main() {
  vec4 pc = u_view * vec4(a_point, 1.0);
  float W = u_size.x, H = u_size.y;
  gl_Position = vec4((2.0 * u_K.x * pc.x + (2.0 * u_K.z + 1.0 - W) * pc.z) / W,
                     (-2.0 * u_K.y * pc.y - (2.0 * u_K.w + 1.0 - H) * pc.z) / H, pc.z - 2.0 * ${NEAR}, pc.z);
  v_colour = a_colour;
}`, HEAD + "in vec3 v_colour; out vec4 color; void main() { color = vec4(v_colour, 1.0); }");

  const instances = new ArrayBuffer(40 * N), instF = new Float32Array(instances), instB = new Uint8Array(instances);
  const vao = gl.createVertexArray(), vbo = gl.createBuffer();
  gl.bindVertexArray(vao);
  gl.bindBuffer(gl.ARRAY_BUFFER, vbo);
  gl.bufferData(gl.ARRAY_BUFFER, instances.byteLength, gl.DYNAMIC_DRAW);
  for (const [loc, size, type, norm, offset] of [[0, 3, gl.FLOAT, false, 0], [1, 3, gl.FLOAT, false, 12],
      [2, 3, gl.FLOAT, false, 24], [3, 4, gl.UNSIGNED_BYTE, true, 36]]) {
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, size, type, norm, 40, offset);
    gl.vertexAttribDivisor(loc, 1);
  }
  gl.bindVertexArray(null);
  const empty = gl.createVertexArray();

  let panoramaTexture = null;
  if (meta.panorama) {
    const img = section("panorama_rgb"), [h, w] = meta.sections.panorama_rgb.shape;
    panoramaTexture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, panoramaTexture);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB8, w, h, 0, gl.RGB, gl.UNSIGNED_BYTE, img);
    for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
  }
  const halfFloat = !!gl.getExtension("EXT_color_buffer_float");
  let target = null;
  function ensureTarget(w, h) {
    if (!halfFloat || (target && target.w === w && target.h === h)) return;
    if (target) { gl.deleteTexture(target.tex); gl.deleteFramebuffer(target.fb); }
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, tex);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA16F, w, h);
    const fb = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, tex, 0);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    target = {w, h, tex, fb};
  }

  // ---- cameras: cam_from_world row-major (OpenCV axes), intrinsics (fx, fy, cx, cy) of a base size ----
  const state = {frame: meta.canonical_frame, view: null, K: null, base: null, fixedScale: null,
                 background: !!(meta.panorama && meta.panorama.on), frusta: true, trajectories: true,
                 playing: null, lastDraw: null, at: null};
  const columnMajor = (m) => [0, 1, 2, 3].flatMap((c) => [0, 1, 2, 3].map((r) => m[4 * r + c]));
  function setCamera(cam, width, height, frame, at) {
    state.view = cam.cam_from_world.slice();
    state.base = {K: cam.K.slice(), width, height};
    if (frame !== undefined) state.frame = Math.min(Math.max(frame, 0), T - 1);
    state.at = at || null;
    resize();
    request();
  }
  function resize() {
    const b = state.base;
    const s = state.fixedScale || Math.max(1, Math.min(DISPLAY_WIDTH / b.width, DISPLAY_HEIGHT / b.height));
    const w = Math.round(b.width * s), h = Math.round(b.height * s);
    state.K = [b.K[0] * s, b.K[1] * s, s * (b.K[2] + 0.5) - 0.5, s * (b.K[3] + 0.5) - 0.5];
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  }
  function centreOf(v) {
    return [0, 1, 2].map((a) => -(v[a] * v[3] + v[4 + a] * v[7] + v[8 + a] * v[11]));
  }

  // ---- overlays: input frusta (at most 30) and trajectory paths, in world coordinates ----
  function overlayGeometry() {
    const pts = [], cols = [], depth = 0.08 * meta.focus_distance;
    const frustum = (cam, w, h, colour) => {
      const v = cam.cam_from_world, c = centreOf(v), [fx, fy, cx, cy] = cam.K;
      const corner = (u, vv) => {
        const d = [(u - cx) / fx * depth, (vv - cy) / fy * depth, depth];
        return [0, 1, 2].map((a) => c[a] + v[a] * d[0] + v[4 + a] * d[1] + v[8 + a] * d[2]);
      };
      const q = [corner(-0.5, -0.5), corner(w - 0.5, -0.5), corner(w - 0.5, h - 0.5), corner(-0.5, h - 0.5)];
      for (let k = 0; k < 4; k++) { pts.push(c, q[k], q[k], q[(k + 1) % 4]); cols.push(colour, colour, colour, colour); }
    };
    const step = Math.max(1, Math.ceil(meta.inputs.length / 30));
    meta.inputs.forEach((cam, i) => { if (i % step === 0) frustum(cam, meta.width, meta.height, [1, 0.85, 0.2]); });
    const frusta = pts.length;
    for (const traj of meta.trajectories) {
      const colour = [0.3, 0.8, 1.0];
      for (let l = 0; l + 1 < traj.steps.length; l++) {
        pts.push(centreOf(traj.steps[l].cam_from_world), centreOf(traj.steps[l + 1].cam_from_world));
        cols.push(colour, colour);
      }
    }
    return {data: new Float32Array(pts.flatMap((p, i) => [...p, ...cols[i]])), frusta,
            total: pts.length};
  }
  const overlay = overlayGeometry();
  const lineVao = gl.createVertexArray(), lineVbo = gl.createBuffer();
  gl.bindVertexArray(lineVao);
  gl.bindBuffer(gl.ARRAY_BUFFER, lineVbo);
  gl.bufferData(gl.ARRAY_BUFFER, overlay.data, gl.STATIC_DRAW);
  gl.enableVertexAttribArray(0); gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 24, 0);
  gl.enableVertexAttribArray(1); gl.vertexAttribPointer(1, 3, gl.FLOAT, false, 24, 12);
  gl.bindVertexArray(null);

  // ---- one frame ----
  function uniforms(prog) {
    gl.useProgram(prog.p);
    if (prog.u.u_view) gl.uniformMatrix4fv(prog.u.u_view, false, columnMajor(state.view));
    if (prog.u.u_K) gl.uniform4fv(prog.u.u_K, state.K);
    if (prog.u.u_size) gl.uniform2f(prog.u.u_size, canvas.width, canvas.height);
  }
  function draw() {
    const w = canvas.width, h = canvas.height;
    place(state.frame);
    const sorted = sortByDepth(state.view);
    for (let k = 0; k < N; k++) {  // back to front
      const i = sorted[N - 1 - k];
      instF[10 * k] = centres[3 * i]; instF[10 * k + 1] = centres[3 * i + 1]; instF[10 * k + 2] = centres[3 * i + 2];
      for (let c = 0; c < 6; c++) instF[10 * k + 3 + c] = covs[6 * i + c];
      instB[40 * k + 36] = rgba[4 * i]; instB[40 * k + 37] = rgba[4 * i + 1];
      instB[40 * k + 38] = rgba[4 * i + 2]; instB[40 * k + 39] = rgba[4 * i + 3];
    }
    gl.bindBuffer(gl.ARRAY_BUFFER, vbo);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, instances);
    ensureTarget(w, h);
    gl.bindFramebuffer(gl.FRAMEBUFFER, halfFloat ? target.fb : null);
    gl.viewport(0, 0, w, h);
    gl.disable(gl.DEPTH_TEST);
    gl.disable(gl.BLEND);
    gl.clearColor(0, 0, 0, 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
    if (state.background && panoramaTexture) {
      uniforms(background);
      gl.uniformMatrix4fv(background.u.u_pano, false, columnMajor(meta.panorama.pano_from_world));
      gl.uniform1f(background.u.u_radius, meta.panorama.radius);
      gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, panoramaTexture);
      gl.uniform1i(background.u.u_panorama, 0);
      gl.bindVertexArray(empty);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
    }
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.ONE, gl.ONE_MINUS_SRC_ALPHA);
    uniforms(splats);
    gl.bindVertexArray(vao);
    gl.drawArraysInstanced(gl.TRIANGLE_STRIP, 0, 4, N);
    gl.disable(gl.BLEND);
    if (halfFloat) {
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      gl.useProgram(present.p);
      gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, target.tex);
      gl.uniform1i(present.u.u_image, 0);
      gl.bindVertexArray(empty);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
    }
    if ((state.frusta && overlay.frusta) || (state.trajectories && overlay.total > overlay.frusta)) {
      uniforms(lines);
      gl.bindVertexArray(lineVao);
      if (state.frusta) gl.drawArrays(gl.LINES, 0, overlay.frusta);
      if (state.trajectories) gl.drawArrays(gl.LINES, overlay.frusta, overlay.total - overlay.frusta);
    }
    gl.bindVertexArray(null);
    showState();
  }
  let pending = false;
  function request() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => { pending = false; draw(); });
  }

  // ---- controls ----
  const slider = document.getElementById("viewer-time"), label = document.getElementById("viewer-frame");
  const playButton = document.getElementById("viewer-play");
  slider.max = String(T - 1);
  function showState() {
    slider.value = String(Math.round(state.frame));
    const lo = Math.floor(state.frame);
    label.textContent = `frame ${state.frame.toFixed(state.frame === lo ? 0 : 2)} (0-${T - 1}), t = ${meta.inputs[lo].time}`
      + (state.at ? `, ${state.at}` : "");
  }
  slider.addEventListener("input", () => { stop(); state.frame = Number(slider.value); request(); });
  function stop() {
    if (state.playing) cancelAnimationFrame(state.playing.handle);
    state.playing = null;
    playButton.textContent = "Play";
  }
  function play(path) {  // path: null (time only) or a trajectory's steps
    stop();
    const start = performance.now(), first = state.frame, fps = meta.fps || 10;
    playButton.textContent = "Pause";
    const tick = (now) => {
      // the frame's time stamp can precede the click that started the playback: never before step 0
      const steps = Math.max(0, (now - start) / 1000 * fps);
      if (path) {
        const l = Math.floor(steps);
        if (l >= path.steps.length) { stop(); return; }
        const s = path.steps[l];
        setCamera(s, path.width, path.height, s.frame, `trajectory ${path.index}, step ${l + 1} of ${path.steps.length}`);
      } else {
        state.frame = (first + steps) % T;
        request();
      }
      state.playing = {handle: requestAnimationFrame(tick)};
    };
    state.playing = {handle: requestAnimationFrame(tick)};
  }
  playButton.addEventListener("click", () => (state.playing ? stop() : play(null)));
  function jumpInput(i) { const c = meta.inputs[i]; setCamera(c, meta.width, meta.height, c.frame, `input camera ${i}`); }
  function jumpView(k) {
    const v = meta.views[k];
    setCamera(v, v.width, v.height, v.frame, `${v.split} view ${v.item}`);
  }
  function jumpTrajectory(m) {
    const traj = meta.trajectories[m], s = traj.steps[0];
    setCamera(s, traj.width, traj.height, s.frame, `trajectory ${traj.index}`);
    play(traj);
  }
  function buttons(id, items, text, onClick, attr) {
    const box = document.getElementById(id);
    items.forEach((item, i) => {
      const b = document.createElement("button");
      b.type = "button"; b.textContent = text(item, i); b.dataset[attr] = String(i);
      b.addEventListener("click", () => { stop(); onClick(i); });
      box.appendChild(b);
    });
  }
  buttons("viewer-inputs", meta.inputs, (c, i) => String(i), jumpInput, "camera");
  buttons("viewer-views", meta.views, (v) => `${v.split} ${v.item}`, jumpView, "view");
  buttons("viewer-trajectories", meta.trajectories, (t) => `trajectory ${t.index}`, jumpTrajectory, "trajectory");
  for (const [id, key] of [["viewer-frusta", "frusta"], ["viewer-paths", "trajectories"], ["viewer-background", "background"]]) {
    const box = document.getElementById(id);
    box.checked = state[key];
    if (key === "background" && !panoramaTexture) box.disabled = true;
    box.addEventListener("change", () => { state[key] = box.checked; request(); });
  }

  // Orbit (drag) about a point ahead of the camera, look around (shift or right drag), fly (W A S D, Q E), dolly (wheel).
  const up = meta.panorama ? meta.panorama.up : [0, -1, 0];
  function rotateAbout(axis, angle, pivot) {  // rotate the camera rigidly about a world axis through pivot
    const [x, y, z] = axis, c = Math.cos(angle), s = Math.sin(angle), t = 1 - c;
    const Q = [t * x * x + c, t * x * y - s * z, t * x * z + s * y, t * x * y + s * z, t * y * y + c, t * y * z - s * x,
               t * x * z - s * y, t * y * z + s * x, t * z * z + c];
    const v = state.view, C = centreOf(v), d = [0, 1, 2].map((a) => C[a] - pivot[a]);
    const C2 = [0, 1, 2].map((a) => pivot[a] + Q[3 * a] * d[0] + Q[3 * a + 1] * d[1] + Q[3 * a + 2] * d[2]);
    const R = [0, 1, 2].map((r) => [0, 1, 2].map((c2) =>  // R Q^T
      v[4 * r] * Q[3 * c2] + v[4 * r + 1] * Q[3 * c2 + 1] + v[4 * r + 2] * Q[3 * c2 + 2]));
    for (let r = 0; r < 3; r++) {
      for (let c2 = 0; c2 < 3; c2++) v[4 * r + c2] = R[r][c2];
      v[4 * r + 3] = -(R[r][0] * C2[0] + R[r][1] * C2[1] + R[r][2] * C2[2]);
    }
    state.at = null;
  }
  function ahead(distance) {
    const v = state.view, C = centreOf(v);
    return [0, 1, 2].map((a) => C[a] + v[8 + a] * distance);
  }
  function move(dx, dy, dz) {  // in camera axes
    const v = state.view;
    [dx, dy, dz].forEach((d, r) => { v[4 * r + 3] -= d; });  // the centre moves by R^T d
    state.at = null;
  }
  let drag = null;
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointerdown", (e) => {
    drag = {x: e.clientX, y: e.clientY, look: e.shiftKey || e.button === 2};
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = (e.clientX - drag.x) * 0.005, dy = (e.clientY - drag.y) * 0.005, v = state.view;
    drag.x = e.clientX; drag.y = e.clientY;
    const pivot = drag.look ? centreOf(v) : ahead(meta.focus_distance);
    rotateAbout(up, drag.look ? dx : -dx, pivot);
    rotateAbout([v[0], v[1], v[2]], drag.look ? -dy : dy, pivot);
    request();
  });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    move(0, 0, -Math.sign(e.deltaY) * 0.05 * meta.focus_distance);
    request();
  }, {passive: false});
  canvas.tabIndex = 0;
  canvas.addEventListener("keydown", (e) => {
    const step = 0.03 * meta.focus_distance;
    const moves = {w: [0, 0, step], s: [0, 0, -step], a: [-step, 0, 0], d: [step, 0, 0], q: [0, step, 0], e: [0, -step, 0]};
    const m = moves[e.key.toLowerCase()];
    if (m) { e.preventDefault(); move(...m); request(); }
  });

  // ---- the page's API ----
  window.pastelViewer = {
    count: N, halfFloat, frames: T,
    state: () => ({frame: state.frame, cam_from_world: state.view.slice(), K: state.K.slice(), width: canvas.width,
                   height: canvas.height, background: state.background, frusta: state.frusta,
                   trajectories: state.trajectories, at: state.at}),
    decoded: () => ({static: staticSet, dynamic: dynamicSet, weights}),
    positions: (frame) => { place(frame); return Array.from(centres); },
    setScale: (s) => { state.fixedScale = s; resize(); },
    setFrame: (f) => { stop(); state.frame = f; },
    setOverlays: (on) => { state.frusta = on; state.trajectories = on; },
    setBackground: (on) => { state.background = on && !!panoramaTexture; },
    input: jumpInput, view: jumpView,
    goTo: (camFromWorld, K, width, height, frame) => setCamera({cam_from_world: camFromWorld, K}, width, height, frame),
    render: () => { draw(); gl.finish(); },
    timeFrames: (n) => {  // ms per frame: move the scene, sort, upload, draw, wait for the GPU
      const t0 = performance.now();
      for (let k = 0; k < n; k++) { state.frame = (state.frame + 1) % T; draw(); gl.finish(); }
      return (performance.now() - t0) / n;
    },
  };
  document.getElementById("viewer-fallback").hidden = true;
  document.getElementById("viewer-app").hidden = false;
  root.dataset.state = "ready";
  window.pastelViewer.readyMs = performance.now();  // from the page's navigation: decoding and set-up
  jumpInput(Math.min(Math.max(Math.round(meta.canonical_frame), 0), meta.inputs.length - 1));
})();
