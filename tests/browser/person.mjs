#!/usr/bin/env node
// The person page against the real demo, as a person uses it (headless Chromium through
// playwright-core): the page waits for Start, the person starts the run, guides the arm, and the
// page shows how the run ended. One scenario per call:
//
//   node person.mjs URL OUTDIR --scenario track|place|fault [--chromium PATH]
//
// - track (experiment 1): the page waits (phase "waiting", the Start panel, the arm drawn, t stays
//   0), Start, drag the end effector up into the camera's view, hold until the robot region,
//   release; the tracking error falls below 0.05 V within 5 s; the run's end shows its summary.
// - place (experiment 2): Start; once the robot has brought the arm to the circle, drag it to r_d
//   and place it within 2 mm (held 1.5 s, under 1.5 mm throughout), then hold it there until the
//   run ends; the labels near r_d do not overlap; the run's end shows its summary.
// - fault (experiment 2): Start, push out of the circle with the arrow keys (15 N > the 10 N
//   contact limit): the page shows the fault line, the safety state and torque off.
//
// Screenshots in OUTDIR (waiting.png, ...); prints one JSON line; exit 0 when every check passed.

import fs from "node:fs";
import path from "node:path";
import { launch, openPage, pressStart, dragTo, release, placeAt, waitState, overlappingLabels, sleep, state, dist } from "./person-lib.mjs";

function parseArgs(argv) {
  const pos = [], o = { scenario: null, chromium: "/usr/bin/chromium" };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === "--scenario") o.scenario = argv[++i];
    else if (a === "--chromium") o.chromium = argv[++i];
    else if (a.startsWith("--")) throw new Error(`unknown option ${a}`);
    else pos.push(a);
  }
  if (pos.length !== 2 || !["track", "place", "fault"].includes(o.scenario)) throw new Error("usage: node person.mjs URL OUTDIR --scenario track|place|fault");
  [o.url, o.out] = pos;
  return o;
}

async function main() {
  let o;
  try { o = parseArgs(process.argv.slice(2)); } catch (e) { console.error(`person: ${e.message}`); return 2; }
  fs.mkdirSync(o.out, { recursive: true });
  const report = { scenario: o.scenario, checks: {}, failures: [] };
  const check = (name, ok, why) => { report.checks[name] = !!ok; if (!ok) report.failures.push(`${name}: ${why}`); };
  const shot = (page, name) => page.screenshot({ path: path.join(o.out, name) });
  const b = await launch(o.chromium, o.url);
  const { page } = b;
  try {
    // ---- waiting: the arm and the regions are drawn, nothing runs ----
    const s0 = await openPage(page, o.url);
    await sleep(1000);
    const s1 = await state(page);
    report.phase_before_start = s1.phase;
    check("waits_for_start", s1.phase === "waiting" && s1.t === 0 && s0.t === 0, `phase ${s1.phase}, t ${s0.t} then ${s1.t}`);
    check("start_offered", await page.locator("#start-panel").isVisible(), "no Start panel while waiting");
    check("arm_drawn_while_waiting", (await page.evaluate(() => window.srxTest.eeScreenPos())) !== null, "no end effector on the page");
    await shot(page, "waiting.png");
    const setup = await page.evaluate(() => window.srxTest.setup());
    await pressStart(page);
    report.banner_running = await page.evaluate(() => window.srxTest.banner());

    if (o.scenario === "track") {
      const target = await page.evaluate(() => window.srxTest.fovCentrePlane());
      const d = await dragTo(page, target, { timeoutS: 15, holdUntil: (s) => s.region === "robot" && s.x_valid });
      report.regions_seen = d.regions;
      check("held_by_you", d.heldSeen, "the state never said holder you");
      check("robot_took_over", !!d.reached, `region robot not reached: ${d.regions.join(" > ")}`);
      await shot(page, "guided-into-view.png");
      const released = await release(page);
      check("released", !!released, "after mouse up somebody still holds the arm");
      const t0 = Date.now();
      const tracked = await waitState(page, (s) => s.x_valid && Math.hypot(s.error[0], s.error[1]) < 0.05, 5);
      report.tracked_after_s = tracked ? Math.round((Date.now() - t0) / 10) / 100 : null;
      check("tracks_within_5s", !!tracked, "the error stayed above 0.05 V for 5 s after the release");
      await sleep(500);
      await shot(page, "tracking.png");
    } else if (o.scenario === "place") {
      const rd = setup.trajectory.position, radius = setup.region.radius[0];
      const atCircle = await waitState(page, (s) => dist(s.r, rd) < radius + 0.005 && Math.hypot(s.qd[0], s.qd[1]) < 0.05, 10);
      check("robot_brings_the_arm", !!atCircle, "the robot never brought the arm to the circle");
      report.at_circle_t = atCircle ? atCircle.t : null;
      const p = await placeAt(page, rd, { tolM: 0.0015, holdS: 1.5, timeoutS: 14 });
      report.place = p;
      report.placed_t = (await state(page)).t;
      report.miss_mm = p.miss_m === null ? null : Math.round(p.miss_m * 1e4) / 10;
      check("placed_within_2mm", p.ok && p.miss_m < 0.002, `|r - r_d| = ${report.miss_mm} mm (${p.corrections} corrections; trace ${p.trace.slice(-12).join(", ")})`);
      await sleep(300);
      const lab = await overlappingLabels(page, "arm");
      report.labels = lab.labels;
      check("labels_apart_at_r_d", lab.overlaps.length === 0, `overlapping labels: ${JSON.stringify(lab.overlaps)}`);
      await shot(page, "placed.png");
      // Keep holding it there until the run ends (the recording's final |r - r_d| is the
      // test's second witness); the page lets go by itself at the end.
    } else {
      await page.locator("#arm").focus().catch(() => {});
      const rd = setup.trajectory.position;
      const s = await state(page);
      const away = [s.r[0] - rd[0], s.r[1] - rd[1]];
      const key = Math.abs(away[0]) > Math.abs(away[1]) ? (away[0] > 0 ? "ArrowRight" : "ArrowLeft") : away[1] > 0 ? "ArrowUp" : "ArrowDown";
      await page.keyboard.down(key);
      const faulted = await waitState(page, (st) => st.safety === "faulted" || st.phase === "ended", 8);
      await page.keyboard.up(key);
      check("push_faults", !!faulted, "the 15 N push never faulted the run");
    }

    // ---- the end: the page shows it, and never as a lost connection ----
    // A paced run keeps wall time only on an idle machine: on a loaded one
    // (tests in parallel) the 60 s of experiment 2 took 75 s, so the wait for
    // its end is generous; it returns as soon as the end arrives.
    const ended = await page.waitForFunction(() => { const e = window.srxTest.end(); return e && e.summary; }, null, { timeout: 120000 }).then(() => true, () => false);
    const end = await page.evaluate(() => window.srxTest.end());
    report.outcome = end ? end.outcome : null;
    check("end_shown", ended && (await page.locator("#end-panel").isVisible()), "no end panel with the summary");
    const banner = await page.evaluate(() => window.srxTest.banner());
    report.banner_end = banner;
    if (o.scenario === "fault") {
      check("fault_line_shown", end && end.faulted && /fault/.test(end.outcome) && (await page.locator("#end-outcome").innerText()).includes("contact"), `outcome ${report.outcome}`);
      check("torque_off_shown", /torque is off/.test(banner) && /FAULTED \(torque off\)|disabled \(torque off\)/.test(await page.locator("#st-safety").innerText()), banner);
      await shot(page, "fault.png");
    } else {
      check("completed", end && end.outcome === "completed", `outcome ${report.outcome}`);
      await shot(page, "end.png");
    }
    // The server goes once the page has shown the end: the page then says the run is over, not "lost".
    const closed = await page.waitForFunction(() => window.srxTest.connection() !== "connected", null, { timeout: 15000 }).then(() => true, () => false);
    await sleep(300);
    const after = await page.evaluate(() => window.srxTest.banner());
    report.banner_after_close = after;
    check("server_closed_after_the_page_saw_the_end", closed, "the server stayed up 15 s after the page saw the end");
    check("closed_is_not_lost", !/lost/.test(after) && /over|fault/.test(after), after);
    await shot(page, "after-close.png");
    check("no_page_errors", b.pageErrors.length === 0, b.pageErrors.slice(0, 3).join(" | "));
    check("no_foreign_requests", b.foreign.length === 0, b.foreign.slice(0, 3).join(", "));
  } catch (e) {
    report.failures.push(String(e && e.message ? e.message : e).split("\n")[0]);
    await shot(page, "failure.png").catch(() => {});
  } finally {
    await b.close();
  }
  report.ok = report.failures.length === 0;
  console.log(JSON.stringify(report));
  return report.ok ? 0 : 1;
}

process.exitCode = await main();
