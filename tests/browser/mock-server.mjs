#!/usr/bin/env node
// A mock of the simulated ECU's live person server (protocol v1, see the page's
// header): serves sim-ecu/assets/person.html at GET /, GET /setup, GET /state and
// the WebSocket /person, and moves a crude fake arm so that the page can be seen
// working without the Rust side.
//
// The fake arm is a point mass at the end effector (joint angles come from the
// inverse kinematics, elbow positive): the person's force (a spring-damper from
// the hand, or a direct force), viscous damping, and in the robot region a PD
// pull toward x_d (mapped to the plane). It is NOT the paper's law.
//
//   node mock-server.mjs [--host 127.0.0.1] [--port 8080]
//                        [--experiment visual-tracking|setpoint] [--page FILE]
//
// Prints one line "listening http://HOST:PORT" once it accepts connections.

import http from "node:http";
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { WebSocketServer } from "ws";

const here = path.dirname(fileURLToPath(import.meta.url));
const DEFAULT_PAGE = path.resolve(here, "../../sim-ecu/assets/person.html");

function parseArgs(argv) {
  const o = { host: "127.0.0.1", port: 8080, experiment: "visual-tracking", page: DEFAULT_PAGE };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i], v = argv[i + 1];
    if (a === "--host") { o.host = v; i++; }
    else if (a === "--port") { o.port = Number(v); i++; }
    else if (a === "--experiment") { o.experiment = v; i++; }
    else if (a === "--page") { o.page = path.resolve(v); i++; }
    else if (a === "--help" || a === "-h") { o.help = true; }
    else { throw new Error(`unknown argument ${a} (try --help)`); }
  }
  if (!Number.isInteger(o.port) || o.port < 0 || o.port > 65535) throw new Error("--port needs 0..65535");
  if (!SETUPS[o.experiment]) throw new Error(`--experiment must be one of ${Object.keys(SETUPS).join(", ")}`);
  return o;
}

// The two experiments of the paper, with the numbers of experiments/*.toml.
const SETUPS = {
  "visual-tracking": {
    setup: {
      type: "setup", experiment: "visual-tracking", scenario: "human-robot", task_space: "image",
      duration_s: 30.0, rate_hz: 500.0, l1: 0.35, l2: 0.25,
      camera: { k: 20.0, phi: 0.0, offset: [-7.0, -5.0] },
      fov_v: [[-3, 3], [-3, 3]],
      region: { bounds: "absolute", lower: [-3, -3], upper: [3, 3], n_x: 2, n_h: 20 },
      trajectory: { kind: "circle", center: [-1.0, 1.0], radius: 1.0, period_s: (2 * Math.PI) / 0.4 },
      force_max_n: 25.0,
      target_m: [0.35, 0.25],
    },
    r0: [0.45, 0.0],
  },
  setpoint: {
    setup: {
      type: "setup", experiment: "setpoint", scenario: "robot-human", task_space: "cartesian",
      duration_s: 25.0, rate_hz: 500.0, l1: 0.35, l2: 0.25,
      camera: { k: 20.0, phi: 0.0, offset: [-7.0, -5.0] },
      fov_v: [[-3, 3], [-3, 3]],
      region: { bounds: "relative", radius: [0.1, 0.1], n_x: 2 },
      trajectory: { kind: "setpoint", position: [-0.4, 0.2] },
      force_max_n: 25.0,
      target_m: [-0.45, 0.15],
    },
    r0: [-0.28, 0.25],
  },
};

// ---------- the fake arm ----------
const MASS = 2.0, DAMP = 12.0;            // [kg], [N s/m]
const HAND_K = 150.0, HAND_C = 20.0;      // spring-damper from the hand [N/m], [N s/m]
const ROBOT_K = 60.0, ROBOT_C = 15.0;     // the robot's pull toward x_d [N/m], [N s/m]
const ROBOT_FMAX = 15.0;                  // [N]
const DECAY_S = 0.5;                      // a force that stops arriving decays to zero
const DT = 0.002, STATE_EVERY = 10;       // 500 Hz physics, 50 Hz states

class FakeArm {
  constructor(cfg) {
    this.s = cfg.setup;
    this.r = cfg.r0.slice(); this.v = [0, 0];
    this.t = 0; this.cycle = 0;
    this.holder = null;                   // the client object holding the arm
    this.input = null;                    // {hand:[x,y]} or {force:[fx,fy]}, wall ms
    this.inputAt = 0;
    this.f_e = [0, 0]; this.tau = [0, 0];
    this.q = this.ik(this.r); this.qd = [0, 0];
  }
  camFwd(r) {
    const c = this.s.camera, cs = Math.cos(c.phi), sn = Math.sin(c.phi);
    return [c.k * (cs * r[0] - sn * r[1]) + c.offset[0], c.k * (sn * r[0] + cs * r[1]) + c.offset[1]];
  }
  camInv(x) {
    const c = this.s.camera, cs = Math.cos(c.phi), sn = Math.sin(c.phi);
    const u = (x[0] - c.offset[0]) / c.k, v = (x[1] - c.offset[1]) / c.k;
    return [cs * u + sn * v, -sn * u + cs * v];
  }
  ik(r) {
    const { l1, l2 } = this.s;
    const c2 = Math.max(-1, Math.min(1, (r[0] ** 2 + r[1] ** 2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)));
    const q2 = Math.acos(c2);
    return [Math.atan2(r[1], r[0]) - Math.atan2(l2 * Math.sin(q2), l1 + l2 * Math.cos(q2)), q2];
  }
  jacobianT(q, f) {
    const { l1, l2 } = this.s, s1 = Math.sin(q[0]), c1 = Math.cos(q[0]);
    const s12 = Math.sin(q[0] + q[1]), c12 = Math.cos(q[0] + q[1]);
    const J = [[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]];
    return [J[0][0] * f[0] + J[1][0] * f[1], J[0][1] * f[0] + J[1][1] * f[1]];
  }
  xd(t) {
    const tr = this.s.trajectory;
    if (tr.kind === "setpoint") return tr.position.slice();
    const w = (2 * Math.PI) / tr.period_s; // x_d = c + a (sin wt, cos wt), the paper's circle
    return [tr.center[0] + tr.radius * Math.sin(w * t), tr.center[1] + tr.radius * Math.cos(w * t)];
  }
  f(x, xd, order) {
    const reg = this.s.region;
    let sum = 0;
    for (let i = 0; i < 2; i++) {
      const D = reg.bounds === "relative" ? reg.radius[i] : (x[i] <= xd[i] ? reg.lower[i] : reg.upper[i]) - xd[i];
      sum += Math.pow((x[i] - xd[i]) / D, order);
    }
    return sum - 1;
  }
  sees(xi) {
    const f = this.s.fov_v;
    return xi[0] >= f[0][0] && xi[0] <= f[0][1] && xi[1] >= f[1][0] && xi[1] <= f[1][1];
  }
  region(xi, valid, xd) {
    if (this.s.task_space === "image") {
      if (!valid) return "no_view";
      const order = this.s.region.n_h ?? this.s.region.n_x;
      return this.f(xi, xd, order) <= 0 ? "robot" : "human";
    }
    return this.f(this.r, xd, this.s.region.n_x) <= 0 ? "human" : "robot";
  }
  sat(f, max) {
    const n = Math.hypot(f[0], f[1]);
    return n > max ? [(f[0] * max) / n, (f[1] * max) / n] : f;
  }
  step(wallMs) {
    const s = this.s, t = this.t;
    // the person's force, decaying to zero when it stops arriving
    let fe = [0, 0];
    if (this.input) {
      const age = (wallMs - this.inputAt) / 1000;
      const g = age < DECAY_S ? 1 : Math.max(0, 1 - (age - DECAY_S) / 0.2);
      if (g === 0) { this.input = null; this.holder = null; }
      else if (this.input.hand) {
        const h = this.input.hand;
        fe = [HAND_K * (h[0] - this.r[0]) - HAND_C * this.v[0], HAND_K * (h[1] - this.r[1]) - HAND_C * this.v[1]];
        fe = this.sat(fe, s.force_max_n).map((x) => x * g);
      } else fe = this.sat(this.input.force, s.force_max_n).map((x) => x * g);
    }
    const xdTask = this.xd(t);
    const xi = this.camFwd(this.r), valid = this.sees(xi);
    const x = s.task_space === "image" ? xi : this.r;
    const reg = this.region(xi, valid, xdTask);
    let fr = [0, 0];
    if (reg === "robot" && t > 0.5) {
      const rd = s.task_space === "image" ? this.camInv(xdTask) : xdTask;
      fr = this.sat([ROBOT_K * (rd[0] - this.r[0]) - ROBOT_C * this.v[0], ROBOT_K * (rd[1] - this.r[1]) - ROBOT_C * this.v[1]], ROBOT_FMAX);
    }
    for (let i = 0; i < 2; i++) {
      const a = (fe[i] + fr[i] - DAMP * this.v[i]) / MASS;
      this.v[i] += a * DT; this.r[i] += this.v[i] * DT;
    }
    // keep inside the annulus the arm can reach
    const { l1, l2 } = s, rad = Math.hypot(this.r[0], this.r[1]);
    const rmax = l1 + l2 - 0.002, rmin = Math.abs(l1 - l2) + 0.01;
    if (rad > rmax || rad < rmin) {
      const n = [this.r[0] / Math.max(rad, 1e-9), this.r[1] / Math.max(rad, 1e-9)];
      const lim = rad > rmax ? rmax : rmin;
      this.r = [n[0] * lim, n[1] * lim];
      const vn = this.v[0] * n[0] + this.v[1] * n[1];   // drop the velocity into the limit
      this.v = [this.v[0] - vn * n[0], this.v[1] - vn * n[1]];
    }
    const q = this.ik(this.r);
    this.qd = [(q[0] - this.q[0]) / DT, (q[1] - this.q[1]) / DT];
    this.q = q;
    this.tau = this.jacobianT(q, fr);
    this.f_e = fe;
    this.t += DT; this.cycle++;
    this.last = { xi, valid, x, xdTask, reg };
  }
  state(forClient) {
    const L = this.last;
    const st = {
      type: "state", t: round(this.t, 4), cycle: this.cycle,
      q: this.q.map((v) => round(v, 5)), qd: this.qd.map((v) => round(v, 4)),
      r: this.r.map((v) => round(v, 5)),
      x_image: L.xi.map((v) => round(v, 4)), x_valid: L.valid,
      x_d: L.xdTask.map((v) => round(v, 5)),
      region: L.reg,
      safety: this.t < 0.5 ? "arming" : "enabled",
      tau: this.tau.map((v) => round(v, 4)),
      f_e: this.f_e.map((v) => round(v, 3)),
      error: [L.x[0] - L.xdTask[0], L.x[1] - L.xdTask[1]].map((v) => round(v, 5)),
      holder: this.holder === null ? "none" : this.holder === forClient ? "you" : "other",
    };
    if (this.input && this.input.hand) st.hand_m = this.input.hand.map((v) => round(v, 4));
    return st;
  }
  // A client message; returns an error string or null.
  apply(client, msg, wallMs) {
    if (msg === null || typeof msg !== "object" || Array.isArray(msg)) return "expected a JSON object";
    const keys = Object.keys(msg);
    if (keys.length !== 1) return `expected exactly one of hand_m, force_n, release; got ${keys.join(", ") || "nothing"}`;
    if ("release" in msg) {
      if (msg.release !== true) return "release must be true";
      if (this.holder === client) { this.holder = null; this.input = null; }
      return null;
    }
    const key = keys[0];
    if (key !== "hand_m" && key !== "force_n") return `unknown message field "${key}" (expected hand_m, force_n or release)`;
    const v = msg[key];
    if (!Array.isArray(v) || v.length !== 2 || !v.every((x) => typeof x === "number" && Number.isFinite(x)))
      return `${key} must be [x, y] with two finite numbers`;
    if (key === "hand_m" && Math.hypot(v[0], v[1]) > 5) return "hand_m is more than 5 m from the base";
    this.holder = client;
    this.input = key === "hand_m" ? { hand: v } : { force: v };
    this.inputAt = wallMs;
    return null;
  }
}
const round = (v, d) => Math.round(v * 10 ** d) / 10 ** d;

// ---------- the servers ----------
function main() {
  let opts;
  try { opts = parseArgs(process.argv.slice(2)); } catch (e) { console.error(`mock-server: ${e.message}`); process.exit(2); }
  if (opts.help) {
    console.log("node mock-server.mjs [--host 127.0.0.1] [--port 8080] [--experiment visual-tracking|setpoint] [--page FILE]");
    return;
  }
  const cfg = SETUPS[opts.experiment];
  const arm = new FakeArm(cfg);
  const clients = new Set();

  const server = http.createServer((req, res) => {
    const url = new URL(req.url, "http://x");
    const json = (obj) => { res.writeHead(200, { "content-type": "application/json" }); res.end(JSON.stringify(obj)); };
    if (req.method !== "GET") { res.writeHead(405); res.end("GET only\n"); return; }
    if (url.pathname === "/") {
      fs.readFile(opts.page, (err, data) => {     // read per request: edits show on reload
        if (err) { res.writeHead(500, { "content-type": "text/plain" }); res.end(`cannot read ${opts.page}: ${err.message}\n`); return; }
        res.writeHead(200, { "content-type": "text/html; charset=utf-8", "cache-control": "no-store" });
        res.end(data);
      });
    } else if (url.pathname === "/setup") json(cfg.setup);
    else if (url.pathname === "/state") json(arm.state(null));
    else { res.writeHead(404, { "content-type": "text/plain" }); res.end("not found\n"); }
  });
  const wss = new WebSocketServer({ noServer: true, maxPayload: 4096 });
  server.on("upgrade", (req, socket, head) => {
    if (new URL(req.url, "http://x").pathname !== "/person") { socket.destroy(); return; }
    wss.handleUpgrade(req, socket, head, (ws) => {
      const client = { ws };
      clients.add(client);
      ws.send(JSON.stringify(cfg.setup));
      ws.on("message", (data, isBinary) => {
        let err;
        if (isBinary) err = "send text frames";
        else {
          let msg;
          try { msg = JSON.parse(data.toString("utf8")); } catch { err = "not JSON"; }
          if (!err) err = arm.apply(client, msg, Date.now());
        }
        if (err) ws.send(JSON.stringify({ type: "error", message: err }));
      });
      ws.on("close", () => {
        clients.delete(client);
        if (arm.holder === client) { arm.holder = null; arm.input = null; }
      });
    });
  });

  // Physics in real time: catch up on the wall clock every 10 ms, states at 50 Hz.
  const start = Date.now();
  arm.step(start);
  let steps = 1;
  const timer = setInterval(() => {
    const now = Date.now(), due = Math.floor((now - start) / 1000 / DT);
    while (steps < due) {
      arm.step(now);
      steps++;
      if (steps % STATE_EVERY === 0) {
        for (const c of clients) if (c.ws.readyState === 1) c.ws.send(JSON.stringify(arm.state(c)));
      }
    }
  }, 10);

  server.listen(opts.port, opts.host, () => {
    const a = server.address();
    console.log(`listening http://${a.address}:${a.port} (${opts.experiment})`);
  });
  const stop = () => { clearInterval(timer); for (const c of clients) c.ws.terminate(); server.close(); process.exit(0); };
  process.on("SIGINT", stop);
  process.on("SIGTERM", stop);
}

main();
