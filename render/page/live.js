// The live page drawn by the browser: render/client.py streams the reduced coordinates q(t);
// this script keeps each shown level's surface and basis on the GPU (16-bit codes in an RGBA16I
// texture) and draws u = Φq (warped: R̄(Wq)Φq) in a vertex shader, flat-shaded, coloured by |u|.
// The wire format is documented in render/client.py. window.voxmodal holds the page's own
// measurements (frames drawn and received, bytes, latencies) for the tests and benchmarks.
"use strict";

const LEVEL = 1, FRAME = 2, FLAG_PAUSED = 1, FLAG_AUTO = 2, HEADER_BYTES = 44;
const WARM_UP_FRAMES = 10;
const stats = window.voxmodal = {
  ready: false, received: 0, frameBytes: 0, levelBytes: 0, textBytes: 0, drawn: 0, fps: 0,
  latencies: [], level: null, renderer: "", closed: false,
};
const $ = (id) => document.getElementById(id);
const notice = (text) => { $("notice").textContent = text; };

const canvas = $("canvas");
const gl = canvas.getContext("webgl2", {antialias: false, preserveDrawingBuffer: true});
if (!gl) {
  notice("this browser has no WebGL2: showing the server-rendered view instead");
  const frame = document.createElement("iframe");
  frame.src = "fallback";
  frame.id = "fallback";
  frame.style.cssText = "width: 100%; height: 100%; border: 0";
  canvas.replaceWith(frame);
  $("bar").style.display = $("sliders").style.display = $("bar-legend").style.display = "none";
} else {
  start();
}

function compile(type, source) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
    throw new Error("shader: " + gl.getShaderInfoLog(shader));
  }
  return shader;
}

function vertexShader(quads, width) {
  return `#version 300 es
precision highp float; precision highp int; precision highp isampler2D;
#define QUADS ${quads}
#define WIDTH ${width}
uniform isampler2D codes;
uniform isampler2D rotationCodes;
uniform vec4 q[QUADS];     // q_j times column j's unit: metres per code
uniform vec4 qw[QUADS];    // the same for the rotations: radians per code
uniform int mode;          // 0: the rest shape (ghost), 1: linear, 2: warped
uniform float scale;
uniform mat4 clip;
in vec3 rest;
out float magnitude;
out vec3 world;

vec3 rows(isampler2D tex, bool rotation) {   // the point's three rows of codes times q
  int base = gl_VertexID * 3 * QUADS;
  vec3 s = vec3(0.0);
  for (int a = 0; a < 3; a++) {
    float acc = 0.0;
    for (int t = 0; t < QUADS; t++) {
      int i = base + a * QUADS + t;
      vec4 c = vec4(texelFetch(tex, ivec2(i % WIDTH, i / WIDTH), 0));
      acc += dot(c, rotation ? qw[t] : q[t]);
    }
    s[a] = acc;
  }
  return s;
}

vec3 warp(vec3 w, vec3 u) {    // R̄(ω)u, R̄ = ∫₀¹ R(sω) ds (render/shown.py deform_warped)
  float t2 = dot(w, w), ca, cb;
  if (t2 < 1.0) {
    ca = 0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 * (1.0 / 40320.0 - t2 / 3628800.0)));
    cb = 1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 * (1.0 / 362880.0
         - t2 / 39916800.0)));
  } else {
    float t = sqrt(t2);
    ca = (1.0 - cos(t)) / t2;
    cb = (t - sin(t)) / (t2 * t);
  }
  vec3 c = cross(w, u);
  return u + ca * c + cb * cross(w, c);
}

void main() {
  vec3 u = vec3(0.0);
  if (mode > 0) {
    u = rows(codes, false);
    if (mode == 2) u = warp(rows(rotationCodes, true), u);
  }
  magnitude = length(u);
  world = rest + scale * u;
  gl_Position = clip * vec4(world, 1.0);
}`;
}

const FRAGMENT = `#version 300 es
precision highp float;
uniform sampler2D colormap;
uniform float clim;
uniform vec4 ghost;        // alpha > 0: the rest shape's faint colour
uniform bool lines;
uniform vec3 light;         // a key light above and right of the eye: faces differ in any view
in float magnitude;
in vec3 world;
out vec4 colour;
void main() {
  vec3 n = normalize(cross(dFdx(world), dFdy(world)));   // flat shading: no normals needed
  float shade = lines ? 1.0 : 0.3 + 0.7 * abs(dot(n, light));
  vec3 base = ghost.a > 0.0 ? ghost.rgb
                            : texture(colormap, vec2(clamp(magnitude / clim, 0.0, 1.0), 0.5)).rgb;
  colour = vec4(base * shade, ghost.a > 0.0 ? ghost.a : 1.0);
}`;

function start() {
  const debug = gl.getExtension("WEBGL_debug_renderer_info");
  stats.renderer = debug ? gl.getParameter(debug.UNMASKED_RENDERER_WEBGL) : "WebGL2";
  const socket = new WebSocket(`ws://${location.host}/ws`);
  socket.binaryType = "arraybuffer";
  const levels = [];
  let model = null, program = null, captureProgram = null, uniforms = {}, latest = null, message = "";
  let style = "shaded", dirty = true, lastDraw = null, readoutAt = 0, seq = 0, pending = null;
  let intervals = [], zoom = 1.0, camera = null, warmUp = WARM_UP_FRAMES;

  socket.onmessage = (event) => {
    if (typeof event.data === "string") {
      stats.textBytes += event.data.length;
      const msg = JSON.parse(event.data);
      if (msg.type === "model") setUp(msg);
      else if (msg.type === "message") message = msg.text;
      return;
    }
    const buffer = event.data, kind = new DataView(buffer).getUint32(0, true);
    if (kind === LEVEL) {
      stats.levelBytes += buffer.byteLength;
      loadLevel(buffer);
    } else if (kind === FRAME) {
      stats.frameBytes += buffer.byteLength;
      stats.received += 1;
      latest = readFrame(buffer);
      dirty = true;
    }
  };
  socket.onclose = () => {
    stats.closed = true;
    notice("the server has stopped: the connection closed");
  };
  const send = (msg) => { if (socket.readyState === 1) socket.send(JSON.stringify(msg)); };

  function setUp(info) {
    model = info;
    const [dx, dy, dz] = info.camera.direction, norm = Math.hypot(dx, dy, dz);
    camera = {direction: [dx / norm, dy / norm, dz / norm], up: info.camera.up};
    const quads = Math.ceil(info.columns / 4);
    program = gl.createProgram();
    gl.attachShader(program, compile(gl.VERTEX_SHADER, vertexShader(quads, 2048)));
    gl.attachShader(program, compile(gl.FRAGMENT_SHADER, FRAGMENT));
    gl.bindAttribLocation(program, 0, "rest");
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
      throw new Error("program: " + gl.getProgramInfoLog(program));
    }
    for (const name of ["mode", "clip", "colormap", "clim", "ghost", "lines", "light"]) {
      uniforms[name] = gl.getUniformLocation(program, name);
    }
    const cmap = gl.createTexture();
    gl.activeTexture(gl.TEXTURE2);
    gl.bindTexture(gl.TEXTURE_2D, cmap);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB8, 256, 1, 0, gl.RGB, gl.UNSIGNED_BYTE,
                  new Uint8Array(info.colormap));
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    const stops = [];
    for (let i = 0; i <= 8; i++) {
      const j = Math.round(255 * (1 - i / 8)) * 3, c = info.colormap;
      stops.push(`rgb(${c[j]},${c[j + 1]},${c[j + 2]}) ${100 * i / 8}%`);
    }
    $("bar-legend").style.background = `linear-gradient(${stops.join(",")})`;
    $("legend-top").textContent = info.clim.toPrecision(3);
    for (const [name, [lo, hi, step, value]] of Object.entries(info.sliders)) {
      const input = $(`slider-${name}`);
      Object.assign(input, {min: lo, max: hi, step: step});
      input.value = value;
      input.addEventListener("input", () => {
        seq += 1;
        if (pending === null) pending = {seq: seq, t0: performance.now()};
        send({type: "controls", [name]: parseFloat(input.value), seq: seq});
      });
    }
    for (const kind of ["pause", "rest", "coarser", "finer", "auto"]) {
      $(`btn-${kind}`).addEventListener("click", () => send({type: kind}));
    }
    $("btn-style").addEventListener("click", () => {
      style = style === "shaded" ? "wireframe" : "shaded";
      dirty = true;
    });
    hookMouse();
    requestAnimationFrame(draw);
  }

  // The vertex shader's output for the latest frame, read back by transform feedback: what
  // the tests compare against u = Φq formed from the same level's bytes in Python.
  stats.capture = () => {
    const level = levels[latest.level];
    if (!captureProgram) {
      captureProgram = gl.createProgram();
      gl.attachShader(captureProgram, compile(gl.VERTEX_SHADER,
                                              vertexShader(Math.ceil(model.columns / 4), 2048)));
      gl.attachShader(captureProgram, compile(gl.FRAGMENT_SHADER, FRAGMENT));
      gl.bindAttribLocation(captureProgram, 0, "rest");
      gl.transformFeedbackVaryings(captureProgram, ["world", "magnitude"],
                                   gl.INTERLEAVED_ATTRIBS);
      gl.linkProgram(captureProgram);
      if (!gl.getProgramParameter(captureProgram, gl.LINK_STATUS)) {
        throw new Error("capture: " + gl.getProgramInfoLog(captureProgram));
      }
    }
    const n = level.nPoints, out = gl.createBuffer(), feedback = gl.createTransformFeedback();
    gl.bindBuffer(gl.TRANSFORM_FEEDBACK_BUFFER, out);
    gl.bufferData(gl.TRANSFORM_FEEDBACK_BUFFER, 16 * n, gl.STREAM_READ);
    gl.useProgram(captureProgram);
    const frame = latest;
    setModalUniforms(captureProgram, level, frame, 1);
    gl.uniform1i(gl.getUniformLocation(captureProgram, "colormap"), 2);  // not an integer unit
    gl.uniformMatrix4fv(gl.getUniformLocation(captureProgram, "clip"), false,
                        new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]));
    gl.bindVertexArray(level.vao);
    gl.bindTransformFeedback(gl.TRANSFORM_FEEDBACK, feedback);
    gl.bindBufferBase(gl.TRANSFORM_FEEDBACK_BUFFER, 0, out);
    gl.enable(gl.RASTERIZER_DISCARD);
    gl.beginTransformFeedback(gl.POINTS);
    gl.drawArrays(gl.POINTS, 0, n);
    gl.endTransformFeedback();
    gl.disable(gl.RASTERIZER_DISCARD);
    gl.bindBufferBase(gl.TRANSFORM_FEEDBACK_BUFFER, 0, null);
    const result = new Float32Array(4 * n);
    gl.bindBuffer(gl.TRANSFORM_FEEDBACK_BUFFER, out);
    gl.getBufferSubData(gl.TRANSFORM_FEEDBACK_BUFFER, 0, result);
    gl.bindVertexArray(null);
    gl.deleteBuffer(out);
    gl.deleteTransformFeedback(feedback);
    return {index: frame.level, size: level.size, q: Array.from(frame.q), scale: model.scale,
            output: Array.from(result)};
  };

  function setModalUniforms(prog, level, frame, mode) {   // q and the codes of one frame
    const k4 = level.unit.length, q = new Float32Array(k4), qw = new Float32Array(k4);
    for (let j = 0; j < frame.q.length; j++) {
      q[j] = frame.q[j] * level.unit[j];
      if (level.warped) qw[j] = frame.q[j] * level.rotationUnit[j];
    }
    const at = (name) => gl.getUniformLocation(prog, name);
    gl.uniform4fv(at("q"), q);
    gl.uniform4fv(at("qw"), qw);
    gl.uniform1f(at("scale"), model.scale);
    gl.uniform1i(at("mode"), level.warped ? 2 : mode);
    gl.uniform1i(at("codes"), 0);
    gl.uniform1i(at("rotationCodes"), 1);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, level.codes);
    gl.activeTexture(gl.TEXTURE1);
    gl.bindTexture(gl.TEXTURE_2D, level.warped ? level.rotationCodes : level.codes);
  }

  function loadLevel(buffer) {
    const view = new DataView(buffer), length = view.getUint32(4, true);
    const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 8, length)));
    const body = 8 + length, s = header.sections;
    const part = (Type, name) => new Type(buffer, body + s[name][0], s[name][1]);
    const maxTexture = gl.getParameter(gl.MAX_TEXTURE_SIZE);
    if (header.rows > maxTexture || header.width > maxTexture) {
      notice(`level ${header.size}x needs a ${header.width}x${header.rows} texture, beyond this` +
             ` browser's ${maxTexture}: press coarser`);
      return;
    }
    const level = {size: header.size, nPoints: header.n_points, warped: header.warped,
                   unit: part(Float32Array, "unit")};
    level.vao = gl.createVertexArray();
    gl.bindVertexArray(level.vao);
    gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer());
    gl.bufferData(gl.ARRAY_BUFFER, part(Float32Array, "rest"), gl.STATIC_DRAW);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    const triangles = part(Uint32Array, "triangles");
    level.triangles = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, level.triangles);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, triangles, gl.STATIC_DRAW);
    level.nTriangleIndices = triangles.length;
    gl.bindVertexArray(null);
    level.edges = gl.createBuffer();   // a quad's 4 edges: its two triangles less the diagonal
    const edges = new Uint32Array(triangles.length / 6 * 8);
    for (let f = 0, e = 0; f < triangles.length; f += 6, e += 8) {
      const a = triangles[f], b = triangles[f + 1], c = triangles[f + 2], d = triangles[f + 5];
      edges.set([a, b, b, c, c, d, d, a], e);
    }
    level.nEdgeIndices = edges.length;
    level.edgeData = edges;
    level.codes = integerTexture(part(Int16Array, "codes"), header.width, header.rows);
    if (header.warped) {
      level.rotationUnit = part(Float32Array, "rotation_unit");
      level.rotationCodes = integerTexture(part(Int16Array, "rotation_codes"), header.width,
                                           header.rows);
    }
    levels[header.index] = level;
    warmUp = WARM_UP_FRAMES;   // the next frames compile and upload: not the page's rate
    dirty = true;
  }

  function integerTexture(data, width, rows) {
    const texture = gl.createTexture();
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA16I, width, rows, 0, gl.RGBA_INTEGER, gl.SHORT, data);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    return texture;
  }

  function readFrame(buffer) {
    const u = new Uint32Array(buffer, 0, 4), f = new Float32Array(buffer, 16, 7);
    return {seq: u[1], level: u[2], paused: (u[3] & FLAG_PAUSED) !== 0,
            auto: (u[3] & FLAG_AUTO) !== 0, time: f[0], dropped: f[1], force: f[2],
            muscle: f[3], external: f[4], angle: f[5], stepMs: f[6],
            q: new Float32Array(buffer, HEADER_BYTES)};
  }

  function axes() {   // the camera's right, up and toward-the-eye directions
    const z = camera.direction, x = normalize(cross(camera.up, z));
    return [x, cross(z, x), z];
  }

  function clipMatrix(aspect) {   // parallel projection onto the camera's plane
    const {center, radius} = model.camera, [x, y, z] = axes();
    const hh = radius / zoom, hw = hh * aspect, depth = 3 * radius;
    const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    const m = new Float32Array(16);
    for (let i = 0; i < 3; i++) {
      m[4 * i] = x[i] / hw;
      m[4 * i + 1] = y[i] / hh;
      m[4 * i + 2] = -z[i] / depth;
    }
    m[12] = -dot(x, center) / hw;
    m[13] = -dot(y, center) / hh;
    m[14] = dot(z, center) / depth;
    m[15] = 1;
    return m;
  }

  function hookMouse() {
    let drag = null;
    canvas.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY]; });
    window.addEventListener("mouseup", () => { drag = null; });
    window.addEventListener("mousemove", (e) => {
      if (drag === null) return;
      const [dx, dy] = [e.clientX - drag[0], e.clientY - drag[1]];
      drag = [e.clientX, e.clientY];
      let d = rotate(camera.direction, camera.up, -dx * 0.01);      // about the up axis
      const right = normalize(cross(camera.up, d));
      d = rotate(d, right, dy * 0.01);                               // about the right axis
      camera.up = normalize(cross(d, right));
      camera.direction = normalize(d);
      dirty = true;
    });
    canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      zoom *= Math.exp(-e.deltaY * 0.001);
      dirty = true;
    }, {passive: false});
  }

  function draw(now) {
    requestAnimationFrame(draw);
    const level = latest && (levels[latest.level] || levels.find((l) => l));
    if (!dirty || !level) return;
    dirty = false;
    const width = Math.round(canvas.clientWidth * devicePixelRatio);
    const height = Math.round(canvas.clientHeight * devicePixelRatio);
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
    gl.viewport(0, 0, width, height);
    gl.clearColor(1, 1, 1, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.useProgram(program);
    setModalUniforms(program, level, latest, 1);
    gl.uniformMatrix4fv(uniforms.clip, false, clipMatrix(width / height));
    gl.uniform1f(uniforms.clim, model.clim);
    const [right, up, eye] = axes();
    gl.uniform3fv(uniforms.light, normalize(eye.map((v, i) => v + 0.6 * up[i] + 0.3 * right[i])));
    gl.uniform1i(uniforms.colormap, 2);
    gl.bindVertexArray(level.vao);
    gl.uniform4f(uniforms.ghost, 0, 0, 0, 0);
    if (style === "wireframe") {
      gl.uniform1i(uniforms.lines, 1);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, level.edges);
      if (!level.edgesLoaded) {
        gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, level.edgeData, gl.STATIC_DRAW);
        level.edgesLoaded = true;
      }
      gl.drawElements(gl.LINES, level.nEdgeIndices, gl.UNSIGNED_INT, 0);
    } else {
      gl.uniform1i(uniforms.lines, 0);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, level.triangles);
      gl.drawElements(gl.TRIANGLES, level.nTriangleIndices, gl.UNSIGNED_INT, 0);
    }
    // the rest shape, faint and pushed back in depth (no z-fighting near rest)
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, level.triangles);
    gl.uniform1i(uniforms.lines, 0);
    gl.uniform1i(uniforms.mode, 0);
    gl.uniform4f(uniforms.ghost, 0.83, 0.83, 0.83, 0.2);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    gl.depthMask(false);
    gl.enable(gl.POLYGON_OFFSET_FILL);
    gl.polygonOffset(4.0, 40.0);
    gl.drawElements(gl.TRIANGLES, level.nTriangleIndices, gl.UNSIGNED_INT, 0);
    gl.disable(gl.POLYGON_OFFSET_FILL);
    gl.depthMask(true);
    gl.disable(gl.BLEND);
    gl.bindVertexArray(null);
    stats.drawn += 1;
    stats.level = level.size;
    if (lastDraw !== null) {
      const interval = now - lastDraw, rate = 1000 / Math.max(interval, 1e-3);
      stats.fps = stats.fps === 0 ? rate : 0.9 * stats.fps + 0.1 * rate;
      if (warmUp > 0) warmUp -= 1;
      else intervals.push(Math.round(interval * 100) / 100);
    }
    lastDraw = now;
    if (pending !== null && latest.seq >= pending.seq) {
      stats.latencies.push(performance.now() - pending.t0);
      pending = null;
    }
    if (now - readoutAt > 250) {
      readoutAt = now;
      send({type: "frames", ms: intervals});
      intervals = [];
      readout(level);
    }
    stats.ready = true;
  }

  function readout(level) {
    const f = latest, perFrame = stats.received ? stats.frameBytes / stats.received : 0;
    $("readout").textContent =
      `${stats.fps.toFixed(1).padStart(5)} fps   simulated ${model.simulated}x, ` +
      `${model.description}   shown ${level.size}x (${level.nPoints.toLocaleString("en")} ` +
      `points, ${f.auto ? "auto" : "fixed"}), drawn by this page\n` +
      `t = ${f.time.toFixed(2).padStart(6)} s${f.paused ? "  PAUSED" : ""}` +
      `${f.dropped > 0 ? ` (${f.dropped.toFixed(1)} s behind the clock)` : ""}   force ` +
      `${newtons(f.force).padStart(6)} N (muscle ${newtons(f.muscle)} + external ` +
      `${newtons(f.external)})   joint ${f.angle.toFixed(1).padStart(5)} deg\n` +
      `frame: server step ${f.stepMs.toFixed(2)} ms, ${Math.round(perFrame)} B per frame   ` +
      `scale ${Number(model.scale.toPrecision(3))}   ${stats.renderer}` +
      (message ? `\n${message}` : "");
  }
}

function newtons(force) {   // render/live.py newtons: 0.1 N resolution, millinewtons in 2 digits
  return Math.abs(force) >= 0.1 || force === 0 ? force.toFixed(1) : force.toPrecision(2);
}

function cross(a, b) {
  return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
}

function normalize(v) {
  const n = Math.hypot(...v);
  return v.map((x) => x / n);
}

function rotate(v, axis, angle) {   // Rodrigues' formula
  const k = normalize(axis), c = Math.cos(angle), s = Math.sin(angle);
  const kv = cross(k, v), kd = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
  return v.map((x, i) => x * c + kv[i] * s + k[i] * kd * (1 - c));
}
