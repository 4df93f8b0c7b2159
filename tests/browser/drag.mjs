#!/usr/bin/env node
// The browser test of the live person page: a headless Chromium opens the page,
// waits for the first state, grabs the end effector with the mouse and drags it
// toward a target (default: the centre of the camera's view mapped to the
// table), holds until the state's region is the one wanted (default "robot"),
// lets go and checks that the arm is released. Screenshots: before.png,
// during.png, after.png in OUTDIR. Prints one JSON line; exit 0 on success,
// 1 on failure, 2 on bad arguments.
//
//   node drag.mjs URL OUTDIR [--target X,Y] [--until robot|human|no_view]
//                            [--timeout S] [--chromium PATH] [--strict-fps]

import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { chromium } from "playwright-core";

const USAGE = "usage: node drag.mjs URL OUTDIR [--target X,Y] [--until robot|human|no_view] [--timeout S] [--chromium PATH] [--strict-fps]";

function parseArgs(argv) {
  const pos = [], o = { target: null, until: "robot", timeoutS: 20, chromium: "/usr/bin/chromium", strictFps: false };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i], v = argv[i + 1];
    if (a === "--target") {
      const t = String(v).split(",").map(Number);
      if (t.length !== 2 || !t.every(Number.isFinite)) throw new Error("--target needs X,Y in metres, e.g. 0.35,0.25");
      o.target = t; i++;
    } else if (a === "--until") {
      if (!["robot", "human", "no_view"].includes(v)) throw new Error("--until needs robot, human or no_view");
      o.until = v; i++;
    } else if (a === "--timeout") {
      o.timeoutS = Number(v); i++;
      if (!(o.timeoutS > 0)) throw new Error("--timeout needs a positive number of seconds");
    } else if (a === "--chromium") { o.chromium = v; i++; }
    else if (a === "--strict-fps") o.strictFps = true;
    else if (a.startsWith("--")) throw new Error(`unknown option ${a}`);
    else pos.push(a);
  }
  if (pos.length !== 2) throw new Error("need URL and OUTDIR");
  o.url = pos[0]; o.out = pos[1];
  return o;
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function main() {
  let o;
  try { o = parseArgs(process.argv.slice(2)); } catch (e) { console.error(`drag: ${e.message}\n${USAGE}`); return 2; }
  if (!fs.existsSync(o.chromium)) {
    console.error(`drag: no Chromium at ${o.chromium}; install Debian's (apt-get install chromium) or pass --chromium PATH`);
    return 2;
  }
  fs.mkdirSync(o.out, { recursive: true });
  const report = { ok: false, url: o.url, until: o.until, checks: {}, failures: [] };
  const fail = (why) => report.failures.push(why);
  const userData = fs.mkdtempSync(path.join(os.tmpdir(), "srx-drag-"));
  let ctx;
  try {
    ctx = await chromium.launchPersistentContext(userData, {
      executablePath: o.chromium,
      headless: true,
      args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"],
      viewport: { width: 1280, height: 860 },
    });
    const page = ctx.pages()[0] || (await ctx.newPage());
    const origin = new URL(o.url).origin;
    const pageErrors = [], foreign = [];
    page.on("pageerror", (e) => pageErrors.push(String(e.message || e)));
    page.on("console", (m) => { if (m.type() === "error") pageErrors.push(`console: ${m.text()}`); });
    page.on("request", (r) => {
      const u = r.url();
      if (!u.startsWith(origin) && !u.startsWith(origin.replace(/^http/, "ws")) && !u.startsWith("data:")) foreign.push(u);
    });

    await page.goto(o.url, { waitUntil: "load", timeout: 15000 });
    await page.waitForFunction(() => window.srxTest && window.srxTest.lastState() !== null, null, { timeout: 15000 });
    // A run that waits for its person (the real server) starts on the page's Start button.
    if ((await page.evaluate(() => window.srxTest.phase())) === "waiting") {
      await page.locator("#start-btn").click();
      await page.waitForFunction(() => window.srxTest.phase() === "running", null, { timeout: 10000 });
    }
    await sleep(1200); // let the plots fill a little, and the rAF rate settle
    const setup = await page.evaluate(() => window.srxTest.setup());
    const s0 = await page.evaluate(() => window.srxTest.lastState());
    report.experiment = setup.experiment;
    report.region_at_start = s0.region;
    // Frame rate: frames counted over 2 s. The page's own drawing time must allow 30 frames/s;
    // the rate itself also depends on how busy the machine is, so it fails only with --strict-fps.
    const f0 = await page.evaluate(() => window.srxTest.frames());
    await sleep(2000);
    const f1 = await page.evaluate(() => window.srxTest.frames());
    report.fps = Math.round((f1 - f0) / 2);
    report.draw_ms = Math.round((await page.evaluate(() => window.srxTest.drawMs())) * 10) / 10;
    report.checks.draw_fits_30fps = report.draw_ms < 1000 / 30;
    if (!report.checks.draw_fits_30fps) fail(`drawing one frame takes ${report.draw_ms} ms (> 33 ms: below 30 frames/s)`);
    if (o.strictFps) {
      report.checks.fps_at_least_30 = report.fps >= 30;
      if (!report.checks.fps_at_least_30) fail(`the page drew ${report.fps} frames/s (< 30)`);
    }
    await page.screenshot({ path: path.join(o.out, "before.png") });

    // The page must show a server error: send a malformed message from the page.
    await page.evaluate(() => window.srxTest.sendRaw('{"hand_m":"nowhere"}'));
    const errBox = page.locator("#errors");
    const errShown = await errBox.waitFor({ state: "visible", timeout: 3000 }).then(() => true, () => false);
    const errText = errShown ? await errBox.innerText() : "";
    report.server_error_shown = errText;
    report.checks.shows_server_error = errShown && errText.length > "server: ".length;
    if (!report.checks.shows_server_error) fail("a malformed message got no visible error");

    if (s0.region === o.until) fail(`the region was already "${o.until}" before the grab: nothing to take over (restart the server)`);

    const target = o.target || (await page.evaluate(() => window.srxTest.fovCentrePlane()));
    report.target_m = target;
    const ee = await page.evaluate(() => window.srxTest.eeScreenPos());
    const tgt = await page.evaluate(([x, y]) => window.srxTest.planeToScreen(x, y), target);
    const viewport = page.viewportSize();
    const onScreen = (p) => p && p.x >= 0 && p.y >= 0 && p.x <= viewport.width && p.y <= viewport.height;
    if (!onScreen(ee)) throw new Error(`the end effector is not on screen: ${JSON.stringify(ee)}`);
    if (!onScreen(tgt)) throw new Error(`the target is not on screen: ${JSON.stringify(tgt)}`);

    // Grab and drag in steps, then hold the mouse on the target.
    const regions = [s0.region];
    const seen = (r) => { if (r && regions[regions.length - 1] !== r) regions.push(r); };
    await page.mouse.move(ee.x, ee.y);
    await page.mouse.down();
    const tGrab = Date.now();
    const tGrabSim = (await page.evaluate(() => window.srxTest.lastState())).t;
    const steps = 40;
    let heldSeen = false, reached = null, reachedWall = 0;
    const stepTimes = [];
    for (let i = 1; i <= steps; i++) {
      const f = i / steps, t0 = Date.now();
      await page.mouse.move(ee.x + (tgt.x - ee.x) * f, ee.y + (tgt.y - ee.y) * f);
      await sleep(30);
      const st = await page.evaluate(() => window.srxTest.lastState());
      seen(st.region);
      if (st.holder === "you") heldSeen = true;
      if (!reached && st.region === o.until) { reached = st; reachedWall = Date.now(); }
      stepTimes.push(Date.now() - t0);
    }
    report.drag_step_ms = Math.round(stepTimes.reduce((a, b) => a + b, 0) / stepTimes.length);
    // The picture while held: hand, line to the end effector, force arrow.
    await page.screenshot({ path: path.join(o.out, "during.png") });
    // Hold still on the target until the region is the one wanted: the page must keep
    // resending the hand, or the server lets the force decay after 0.5 s.
    while (!reached && Date.now() - tGrab < o.timeoutS * 1000) {
      const st = await page.evaluate(() => window.srxTest.lastState());
      seen(st.region);
      if (st.holder === "you") heldSeen = true;
      if (st.region === o.until) { reached = st; reachedWall = Date.now(); break; }
      await sleep(50);
    }
    if (reached) {
      // from the grab to the first state in the wanted region, on the page's own log (sim time)
      const log = await page.evaluate(() => window.srxTest.regionLog());
      const first = log.find((e) => e.t >= tGrabSim && e.region === o.until);
      report.take_over_sim_s = Math.round(((first ? first.t : reached.t) - tGrabSim) * 100) / 100;
      report.take_over_wall_s = Math.round((reachedWall - tGrab) / 10) / 100;
      await sleep(300);
      await page.screenshot({ path: path.join(o.out, "during-reached.png") });
    }
    report.checks.holder_you_while_held = heldSeen;
    if (!heldSeen) fail('the state never said holder "you" while the mouse held the arm');
    report.checks.reached_region = !!reached;
    if (!reached) fail(`region "${o.until}" not reached within ${o.timeoutS} s`);

    await page.mouse.up();
    // After the release nobody holds the arm (within 1 s).
    let released = false;
    for (let i = 0; i < 20 && !released; i++) {
      await sleep(50);
      const st = await page.evaluate(() => window.srxTest.lastState());
      seen(st.region);
      released = st.holder === "none" && !st.hand_m;
    }
    report.checks.released = released;
    if (!released) fail("after mouse up the state still shows a holder");
    await sleep(2500); // watch the robot act on its own
    const sEnd = await page.evaluate(() => window.srxTest.lastState());
    seen(sEnd.region);
    report.region_at_end = sEnd.region;
    report.r_end_m = sEnd.r;
    await page.screenshot({ path: path.join(o.out, "after.png") });

    // Arrow keys: a held key pushes with a fixed force and keeps pushing past the server's
    // 0.5 s decay (the page resends it); keyup lets go.
    await page.locator("#arm").focus().catch(() => {});
    await page.keyboard.down("ArrowLeft");
    await sleep(1200);
    const sKey = await page.evaluate(() => window.srxTest.lastState());
    await page.keyboard.up("ArrowLeft");
    report.key_force_n = sKey.f_e;
    report.checks.key_pushes = sKey.holder === "you" && sKey.f_e[0] < -0.3 * setup.force_max_n;
    if (!report.checks.key_pushes) fail(`ArrowLeft held 1.2 s: holder ${sKey.holder}, f_e ${JSON.stringify(sKey.f_e)}`);
    let keyReleased = false;
    for (let i = 0; i < 20 && !keyReleased; i++) {
      await sleep(50);
      keyReleased = (await page.evaluate(() => window.srxTest.lastState())).holder === "none";
    }
    report.checks.key_released = keyReleased;
    if (!keyReleased) fail("after keyup the state still shows a holder");

    report.regions_seen = regions;
    report.checks.no_page_errors = pageErrors.length === 0;
    if (pageErrors.length) fail(`page errors: ${pageErrors.slice(0, 3).join(" | ")}`);
    report.checks.no_foreign_requests = foreign.length === 0;
    if (foreign.length) fail(`the page fetched from elsewhere: ${foreign.slice(0, 3).join(", ")}`);
    report.messages_sent = await page.evaluate(() => window.srxTest.sent());
  } catch (e) {
    fail(String(e && e.message ? e.message : e).split("\n")[0]);
  } finally {
    if (ctx) await ctx.close().catch(() => {});
    fs.rmSync(userData, { recursive: true, force: true });
  }
  report.ok = report.failures.length === 0;
  console.log(JSON.stringify(report));
  return report.ok ? 0 : 1;
}

process.exitCode = await main();
