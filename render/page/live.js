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
const gl = canvas.getContext("webgl2", {antialias: false});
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
uniform int mode;          // 1: linear, 2: warped (the ghost is drawn by DRAW_VERTEX)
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
  vec3 u = rows(codes, false);
  if (mode == 2) u = warp(rows(rotationCodes, true), u);
  magnitude = length(u);
  world = rest + scale * u;
  gl_Position = clip * vec4(world, 1.0);
}`;
}

// The drawing pass: the points the deform pass wrote (xyz, |u|), or the rest shape (w = 1).
const DRAW_VERTEX = `#version 300 es
precision highp float;
uniform mat4 clip;
in vec4 point;
out float magnitude;
out vec3 world;
void main() {
  world = point.xyz;
  magnitude = point.w;
  gl_Position = clip * vec4(world, 1.0);
}`;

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

// The rest shape, drawn once per view into a colour and a depth texture, laid over each frame
// at its own depth: the ghost costs one pass over the pixels, not one over the triangles.
const GHOST_VERTEX = `#version 300 es
in vec2 corner;
void main() { gl_Position = vec4(corner, 0.0, 1.0); }`;

const GHOST_FRAGMENT = `#version 300 es
precision highp float;
uniform sampler2D ghostColour;
uniform sampler2D ghostDepth;
out vec4 colour;
void main() {
  ivec2 at = ivec2(gl_FragCoord.xy);
  vec4 c = texelFetch(ghostColour, at, 0);
  if (c.a == 0.0) discard;
  gl_FragDepth = texelFetch(ghostDepth, at, 0).r;
  colour = vec4(c.rgb, 0.3);
}`;

function link(vertex, fragment, attribute, varyings) {
  const program = gl.createProgram();
  gl.attachShader(program, vertex);
  gl.attachShader(program, fragment);
  gl.bindAttribLocation(program, 0, attribute);
  if (varyings) gl.transformFeedbackVaryings(program, varyings, gl.INTERLEAVED_ATTRIBS);
  gl.linkProgram(program);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
    throw new Error("program: " + gl.getProgramInfoLog(program));
  }
  return program;
}

function start() {
  const debug = gl.getExtension("WEBGL_debug_renderer_info");
  stats.renderer = debug ? gl.getParameter(debug.UNMASKED_RENDERER_WEBGL) : "WebGL2";
  const socket = new WebSocket(`ws://${location.host}/ws`);
  socket.binaryType = "arraybuffer";
  const levels = [];
  let model = null, program = null, deformProgram = null, ghostProgram = null, feedback = null;
  let uniforms = {}, ghost = {}, latest = null, message = "";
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
    const fragment = compile(gl.FRAGMENT_SHADER, FRAGMENT);
    deformProgram = link(compile(gl.VERTEX_SHADER, vertexShader(Math.ceil(info.columns / 4),
                                                                2048)),
                         fragment, "rest", ["world", "magnitude"]);
    program = link(compile(gl.VERTEX_SHADER, DRAW_VERTEX), fragment, "point", null);
    ghostProgram = link(compile(gl.VERTEX_SHADER, GHOST_VERTEX),
                        compile(gl.FRAGMENT_SHADER, GHOST_FRAGMENT), "corner", null);
    feedback = gl.createTransformFeedback();
    gl.useProgram(deformProgram);     // its colour map must not sit on the codes' integer unit
    gl.uniform1i(gl.getUniformLocation(deformProgram, "colormap"), 2);
    for (const name of ["clip", "colormap", "clim", "ghost", "lines", "light"]) {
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
    for (const input of document.querySelectorAll("#sliders input")) {   // this model's only
      if (!(input.id.slice(7) in info.sliders)) input.parentElement.style.display = "none";
    }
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

  // The points drawn for the latest frame, by either path: what the tests compare against
  // u = Φq formed from the same level's bytes in Python.
  stats.capture = (path) => {
    const level = levels[latest.level], result = new Float32Array(4 * level.nPoints);
    level.deformedFor = null;
    deform(level, latest, path || level.path);
    gl.bindBuffer(gl.COPY_READ_BUFFER, level.deformed);
    gl.getBufferSubData(gl.COPY_READ_BUFFER, 0, result);
    gl.bindBuffer(gl.COPY_READ_BUFFER, null);
    return {index: latest.level, size: level.size, q: Array.from(latest.q), scale: model.scale,
            path: path || level.path, output: Array.from(result)};
  };

  // u = Φq (warped: R̄(Wq)Φq) once per point into level.deformed, which the drawing passes
  // read as a plain attribute (a point is shared by ~6 triangles). Two paths: the GPU's vertex
  // shader by transform feedback, or this script over the same codes; each level takes the
  // faster one on this machine (a GPU: the shader; a software WebGL such as SwiftShader, whose
  // transform feedback is slow: the script).
  function deform(level, frame, path) {
    if (level.deformedFor === frame) return;
    level.deformedFor = frame;
    if (path === "script") deformScript(level, frame);
    else deformShader(level, frame);
  }

  function deformShader(level, frame) {
    gl.useProgram(deformProgram);
    setModalUniforms(deformProgram, level, frame);
    gl.bindVertexArray(level.restArray);
    gl.bindTransformFeedback(gl.TRANSFORM_FEEDBACK, feedback);
    gl.bindBufferBase(gl.TRANSFORM_FEEDBACK_BUFFER, 0, level.deformed);
    gl.enable(gl.RASTERIZER_DISCARD);
    gl.beginTransformFeedback(gl.POINTS);
    gl.drawArrays(gl.POINTS, 0, level.nPoints);
    gl.endTransformFeedback();
    gl.disable(gl.RASTERIZER_DISCARD);
    gl.bindBufferBase(gl.TRANSFORM_FEEDBACK_BUFFER, 0, null);
    gl.bindTransformFeedback(gl.TRANSFORM_FEEDBACK, null);
    gl.bindVertexArray(null);
  }

  function deformScript(level, frame) {   // render/shown.py deform / deform_warped, in float64
    const k4 = level.unit.length, n = level.nPoints, scale = model.scale;
    const q = new Float64Array(k4), qw = new Float64Array(k4);
    for (let j = 0; j < frame.q.length; j++) {
      q[j] = frame.q[j] * level.unit[j];
      if (level.warped) qw[j] = frame.q[j] * level.rotationUnit[j];
    }
    const codes = level.codeArray, turns = level.rotationArray, rest = level.restData;
    const out = level.points, u = [0, 0, 0], w = [0, 0, 0];
    for (let i = 0, r = 0; i < n; i++) {
      for (let a = 0; a < 3; a++, r += k4) {
        let su = 0, sw = 0;
        for (let j = 0; j < k4; j++) su += codes[r + j] * q[j];
        if (turns) for (let j = 0; j < k4; j++) sw += turns[r + j] * qw[j];
        u[a] = su;
        w[a] = sw;
      }
      const x = turns ? warp(w, u) : u;
      out[4 * i] = rest[3 * i] + scale * x[0];
      out[4 * i + 1] = rest[3 * i + 1] + scale * x[1];
      out[4 * i + 2] = rest[3 * i + 2] + scale * x[2];
      out[4 * i + 3] = Math.hypot(x[0], x[1], x[2]);
    }
    gl.bindBuffer(gl.ARRAY_BUFFER, level.deformed);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, out);
    gl.bindBuffer(gl.ARRAY_BUFFER, null);
  }

  function choosePath(level) {   // the faster deform path here, timed on the level's own data
    const q = new Float32Array(model.columns).fill(1), times = {}, probe = new Float32Array(4);
    const finish = () => {   // a read back waits for the GPU (gl.finish need not)
      gl.bindBuffer(gl.COPY_READ_BUFFER, level.deformed);
      gl.getBufferSubData(gl.COPY_READ_BUFFER, 0, probe);
      gl.bindBuffer(gl.COPY_READ_BUFFER, null);
    };
    for (const path of ["shader", "script"]) {
      for (let rep = 0; rep < 2; rep++) deform(level, {q: q}, path);   // compiles, warms
      finish();
      const t0 = performance.now();
      for (let rep = 0; rep < 3; rep++) {
        deform(level, {q: q}, path);
        finish();
      }
      times[path] = (performance.now() - t0) / 3;
    }
    level.path = times.shader <= times.script ? "shader" : "script";
    level.pathTimes = times;
    level.deformedFor = null;
  }

  function setModalUniforms(prog, level, frame) {   // q and the codes of one frame
    const k4 = level.unit.length, q = new Float32Array(k4), qw = new Float32Array(k4);
    for (let j = 0; j < frame.q.length; j++) {
      q[j] = frame.q[j] * level.unit[j];
      if (level.warped) qw[j] = frame.q[j] * level.rotationUnit[j];
    }
    const at = (name) => gl.getUniformLocation(prog, name);
    gl.uniform4fv(at("q"), q);
    gl.uniform4fv(at("qw"), qw);
    gl.uniform1f(at("scale"), model.scale);
    gl.uniform1i(at("mode"), level.warped ? 2 : 1);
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
    const triangles = part(Uint32Array, "triangles");
    level.triangles = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, level.triangles);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, triangles, gl.STATIC_DRAW);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, null);
    level.nTriangleIndices = triangles.length;
    const rest = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, rest);
    gl.bufferData(gl.ARRAY_BUFFER, part(Float32Array, "rest"), gl.STATIC_DRAW);
    level.deformed = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, level.deformed);
    gl.bufferData(gl.ARRAY_BUFFER, 16 * header.n_points, gl.DYNAMIC_COPY);
    level.restArray = vertexArray(rest, 3, level.triangles);
    level.deformedArray = vertexArray(level.deformed, 4, level.triangles);
    const edges = new Uint32Array(triangles.length / 6 * 8);  // a quad's 4 edges: its two
    for (let f = 0, e = 0; f < triangles.length; f += 6, e += 8) {   // triangles less the diagonal
      const a = triangles[f], b = triangles[f + 1], c = triangles[f + 2], d = triangles[f + 5];
      edges.set([a, b, b, c, c, d, d, a], e);
    }
    const edgeBuffer = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, edgeBuffer);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, edges, gl.STATIC_DRAW);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, null);
    level.nEdgeIndices = edges.length;
    level.edgeArray = vertexArray(level.deformed, 4, edgeBuffer);
    level.codes = integerTexture(part(Int16Array, "codes"), header.width, header.rows);
    level.codeArray = part(Int16Array, "codes");
    level.restData = part(Float32Array, "rest");
    level.low = [0, 1, 2].map(() => Infinity);
    level.high = [0, 1, 2].map(() => -Infinity);
    for (let i = 0; i < level.restData.length; i++) {
      level.low[i % 3] = Math.min(level.low[i % 3], level.restData[i]);
      level.high[i % 3] = Math.max(level.high[i % 3], level.restData[i]);
    }
    level.points = new Float32Array(4 * header.n_points);
    if (header.warped) {
      level.rotationUnit = part(Float32Array, "rotation_unit");
      level.rotationCodes = integerTexture(part(Int16Array, "rotation_codes"), header.width,
                                           header.rows);
      level.rotationArray = part(Int16Array, "rotation_codes");
    }
    choosePath(level);
    levels[header.index] = level;
    warmUp = WARM_UP_FRAMES;   // the next frames compile and upload: not the page's rate
    dirty = true;
  }

  function vertexArray(buffer, size, elements) {
    const array = gl.createVertexArray();
    gl.bindVertexArray(array);
    gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, size, gl.FLOAT, false, 0, 0);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, elements);
    gl.bindVertexArray(null);
    gl.bindBuffer(gl.ARRAY_BUFFER, null);   // a feedback buffer may be bound nowhere else
    return array;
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
      ghost.view = null;
    });
    canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      zoom *= Math.exp(-e.deltaY * 0.001);
      dirty = true;
      ghost.view = null;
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
    deform(level, latest, level.path);
    gl.viewport(0, 0, width, height);
    gl.clearColor(1, 1, 1, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.enable(gl.CULL_FACE);     // a closed surface, outward: its back faces are hidden
    gl.useProgram(program);
    gl.uniformMatrix4fv(uniforms.clip, false, clipMatrix(width / height));
    gl.uniform1f(uniforms.clim, model.clim);
    const [right, up, eye] = axes();
    gl.uniform3fv(uniforms.light, normalize(eye.map((v, i) => v + 0.6 * up[i] + 0.3 * right[i])));
    gl.uniform1i(uniforms.colormap, 2);
    gl.uniform4f(uniforms.ghost, 0, 0, 0, 0);
    gl.uniform1i(uniforms.lines, style === "wireframe" ? 1 : 0);
    if (style === "wireframe") {
      gl.bindVertexArray(level.edgeArray);
      gl.drawElements(gl.LINES, level.nEdgeIndices, gl.UNSIGNED_INT, 0);
    } else {
      gl.bindVertexArray(level.deformedArray);
      gl.drawElements(gl.TRIANGLES, level.nTriangleIndices, gl.UNSIGNED_INT, 0);
    }
    // the rest shape, faint and pushed back in depth (no z-fighting near rest)
    const view = `${level.size} ${width} ${height}`;
    if (ghost.view !== view) drawGhost(level, width, height, view);
    gl.useProgram(ghostProgram);
    gl.activeTexture(gl.TEXTURE3);
    gl.bindTexture(gl.TEXTURE_2D, ghost.colour);
    gl.activeTexture(gl.TEXTURE4);
    gl.bindTexture(gl.TEXTURE_2D, ghost.depth);
    gl.uniform1i(gl.getUniformLocation(ghostProgram, "ghostColour"), 3);
    gl.uniform1i(gl.getUniformLocation(ghostProgram, "ghostDepth"), 4);
    gl.bindVertexArray(ghost.screen);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    gl.depthMask(false);
    gl.enable(gl.SCISSOR_TEST);            // only the pixels the rest shape can cover
    gl.scissor(...ghost.box);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    gl.disable(gl.SCISSOR_TEST);
    gl.depthMask(true);
    gl.disable(gl.BLEND);
    gl.bindVertexArray(null);
    stats.drawn += 1;
    stats.level = level.size;
    stats.path = level.path;
    stats.pathTimes = level.pathTimes;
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

  function screenBox(level, clip, width, height) {   // the rest shape's pixels, [x, y, w, h]
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    for (let corner = 0; corner < 8; corner++) {
      const p = [0, 1, 2].map((a) => (corner >> a) & 1 ? level.high[a] : level.low[a]);
      const x = clip[0] * p[0] + clip[4] * p[1] + clip[8] * p[2] + clip[12];
      const y = clip[1] * p[0] + clip[5] * p[1] + clip[9] * p[2] + clip[13];
      x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    }
    const left = Math.max(0, Math.floor((x0 + 1) / 2 * width) - 2);
    const bottom = Math.max(0, Math.floor((y0 + 1) / 2 * height) - 2);
    return [left, bottom, Math.min(width, Math.ceil((x1 + 1) / 2 * width) + 2) - left,
            Math.min(height, Math.ceil((y1 + 1) / 2 * height) + 2) - bottom];
  }

  function drawGhost(level, width, height, view) {   // into ghost.colour and ghost.depth
    ghost.box = screenBox(level, clipMatrix(width / height), width, height);
    if (!ghost.frame) {
      ghost.frame = gl.createFramebuffer();
      ghost.colour = gl.createTexture();
      ghost.depth = gl.createTexture();
      ghost.screen = gl.createVertexArray();
      gl.bindVertexArray(ghost.screen);
      gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer());
      gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 3, -1, -1, 3]), gl.STATIC_DRAW);
      gl.enableVertexAttribArray(0);
      gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
      gl.bindVertexArray(null);
      gl.bindBuffer(gl.ARRAY_BUFFER, null);
    }
    if (ghost.size !== `${width} ${height}`) {
      ghost.size = `${width} ${height}`;
      for (const [texture, inner, format, type] of [
        [ghost.colour, gl.RGBA8, gl.RGBA, gl.UNSIGNED_BYTE],
        [ghost.depth, gl.DEPTH_COMPONENT24, gl.DEPTH_COMPONENT, gl.UNSIGNED_INT]]) {
        gl.bindTexture(gl.TEXTURE_2D, texture);
        gl.texImage2D(gl.TEXTURE_2D, 0, inner, width, height, 0, format, type, null);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
      }
      gl.bindFramebuffer(gl.FRAMEBUFFER, ghost.frame);
      gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, ghost.colour, 0);
      gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.TEXTURE_2D, ghost.depth, 0);
      stats.ghost = gl.checkFramebufferStatus(gl.FRAMEBUFFER) === gl.FRAMEBUFFER_COMPLETE;
    }
    gl.bindFramebuffer(gl.FRAMEBUFFER, ghost.frame);
    gl.clearColor(0, 0, 0, 0);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.useProgram(program);
    gl.uniform4f(uniforms.ghost, 0.83, 0.83, 0.83, 1.0);
    gl.uniform1i(uniforms.lines, 0);
    gl.enable(gl.POLYGON_OFFSET_FILL);
    gl.polygonOffset(4.0, 40.0);
    gl.bindVertexArray(level.restArray);
    gl.drawElements(gl.TRIANGLES, level.nTriangleIndices, gl.UNSIGNED_INT, 0);
    gl.bindVertexArray(null);
    gl.disable(gl.POLYGON_OFFSET_FILL);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.clearColor(1, 1, 1, 1);
    ghost.view = view;
  }

  function readout(level) {
    const f = latest, perFrame = stats.received ? stats.frameBytes / stats.received : 0;
    $("readout").textContent =
      `${stats.fps.toFixed(1).padStart(5)} fps   simulated ${model.simulated}x, ` +
      `${model.description}   shown ${level.size}x (${level.nPoints.toLocaleString("en")} ` +
      `points, ${f.auto ? "auto" : "fixed"}), drawn by this page (u = Φq: ${level.path})\n` +
      `t = ${f.time.toFixed(2).padStart(6)} s${f.paused ? "  PAUSED" : ""}` +
      `${f.dropped > 0 ? ` (${f.dropped.toFixed(1)} s behind the clock)` : ""}   force ` +
      `${newtons(f.force).padStart(6)} N` + (model.tissue ? "" : " (" + (model.active ?
        `activation ${f.muscle.toFixed(2)}` :
        `muscle ${newtons(f.muscle)}`) + ` + external ` +
      `${newtons(f.external)})`) +
      (model.active || model.tissue ? "" : `   joint ${f.angle.toFixed(1).padStart(5)} deg`) +
      "\n" +
      `frame: server step ${f.stepMs.toFixed(2)} ms, ${Math.round(perFrame)} B per frame   ` +
      `scale ${Number(model.scale.toPrecision(3))}   ${stats.renderer}` +
      (message ? `\n${message}` : "");
  }
}

function warp(w, u) {   // R̄(ω)u, as the shader's warp (render/shown.py deform_warped)
  const t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
  let ca, cb;
  if (t2 < 1) {
    ca = 0.5 - t2 * (1 / 24 - t2 * (1 / 720 - t2 * (1 / 40320 - t2 / 3628800)));
    cb = 1 / 6 - t2 * (1 / 120 - t2 * (1 / 5040 - t2 * (1 / 362880 - t2 / 39916800)));
  } else {
    const t = Math.sqrt(t2);
    ca = (1 - Math.cos(t)) / t2;
    cb = (t - Math.sin(t)) / (t2 * t);
  }
  const c = cross(w, u), d = cross(w, c);
  return [u[0] + ca * c[0] + cb * d[0], u[1] + ca * c[1] + cb * d[1], u[2] + ca * c[2] + cb * d[2]];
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
