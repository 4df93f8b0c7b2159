#!/usr/bin/env node
// The person page against the real demo, as a person uses it (headless Chromium through
// playwright-core): the page waits for Start, the person starts the run, guides the arm, and the
// page shows how the run ended. One scenario per call:
//
//   node person.mjs URL OUTDIR --scenario track|place|fault|estop|enabling [--chromium PATH]
//
// - track (experiment 1): the page waits (phase "waiting", the Start panel, the arm drawn, t stays
//   0), Start, drag the end effector up into the camera's view, hold until the robot region,
//   release; the tracking error falls below 0.05 V within 5 s; the run's end shows its summary.
// - place (experiment 2): Start; once the robot has brought the arm to the circle, drag it to r_d
//   and place it within 2 mm (held 1.5 s, under 1.5 mm throughout), then hold it there until the
//   run ends; the labels near r_d do not overlap; the run's end shows its summary.
// - fault (experiment 2): Start, push out of the circle with the arrow keys (15 N > the 10 N
//   contact limit): the page shows the fault line, the safety state and torque off.
// - estop (experiment 2): while the run waits, Esc pushes the E-stop in (Start is refused, by the
//   page and by the server) and the Release button pulls it out; then Start, and a click on the
//   E-stop while the robot drives to the circle: the ECU latches Estop (EmergencyStop), the page
//   shows the latch, torque off and the reset, the arm comes to rest, the run ends on the fault.
// - enabling (experiment 1): Start, hold the space bar (the handle's enabling switch) and drag the
//   end effector up into the camera's view; held on for 0.5 s in the robot region, the robot
//   yields (it does not pull the arm from the still hand); let go of both: the robot takes over
//   and tracks within 5 s.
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
  if (pos.length !== 2 || !["track", "place", "fault", "estop", "enabling"].includes(o.scenario)) throw new Error("usage: node person.mjs URL OUTDIR --scenario track|place|fault|estop|enabling");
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
    if (o.scenario === "estop") {
      // The E-stop works before the run too: pushed in (Esc), the run cannot start.
      await page.keyboard.press("Escape");
      const inWaiting = await waitState(page, (s) => s.estop === true, 3);
      check("esc_presses_the_estop", !!inWaiting, "after Esc the state never said estop");
      await sleep(200);
      check("start_refused_while_pressed", await page.locator("#start-btn").isDisabled(), "Start is offered with the E-stop pressed");
      await page.evaluate(() => window.srxTest.sendRaw(JSON.stringify({ start: true })));
      await sleep(400);
      const refused = (await page.evaluate(() => window.srxTest.errors())).some((e) => /E-stop/.test(e));
      check("server_refuses_start_while_pressed", refused && (await state(page)).phase === "waiting", `errors: ${JSON.stringify(await page.evaluate(() => window.srxTest.errors()))}`);
      check("estop_panel_shown_while_waiting", (await page.evaluate(() => window.srxTest.estop())).shown, "no E-stop panel");
      await shot(page, "estop-waiting.png");
      await page.locator("#estop-release").click();
      const out = await waitState(page, (s) => s.estop === false, 3);
      check("release_pulls_it_out", !!out && (await page.locator("#start-btn").isEnabled()), "the E-stop stayed in after Release");
    }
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
    } else if (o.scenario === "estop") {
      // While the robot drives to the circle: click the E-stop, as a person would.
      const driving = await waitState(page, (s) => s.ecu === "Enabled" && s.safety === "enabled" && s.t > 0.05, 10);
      check("robot_drives", !!driving, "the robot never drove");
      const box = await page.locator("#estop").boundingBox();
      const before = await state(page);
      const clickedAt = Date.now();
      await page.mouse.click(box.x + box.width / 2, box.y + box.height / 2);
      report.click_ms = Date.now() - clickedAt;
      const clickedT = (await state(page)).t;
      const latched = await waitState(page, (s) => s.ecu === "Estop", 2);
      report.estop = { pressed_t: before.t, after_click_t: clickedT, click_ms: report.click_ms, latched_t: latched ? latched.t : null, ecu_fault: latched ? latched.ecu_fault : null, speed_before: Math.hypot(before.qd[0], before.qd[1]) };
      check("ecu_latches_estop", !!latched && latched.estop && latched.ecu_fault === "EmergencyStop", `state ${JSON.stringify(latched)}`);
      check("latched_within_a_moment", !!latched && latched.t - before.t < 1.0, `latched ${latched && latched.t - before.t} s after the press`);
      const faultSeen = await waitState(page, (s) => s.safety === "faulted" || s.phase === "ended", 2);
      check("controller_sees_the_stop", !!faultSeen, "the controller's safety never said faulted");
      await sleep(300);
      const e = await page.evaluate(() => window.srxTest.estop());
      const info = await page.locator("#estop-info").innerText();
      report.estop.info = info;
      check("page_shows_the_latch", e.shown && e.pressed && e.ecuLatched && /EmergencyStop/.test(info) && /ResetFaults/.test(info) && /Release/.test(info), JSON.stringify(e));
      check("banner_says_emergency_stop", /EMERGENCY STOP/.test(await page.evaluate(() => window.srxTest.banner())), await page.evaluate(() => window.srxTest.banner()));
      check("estop_button_shows_pressed", (await page.locator("#estop").getAttribute("aria-pressed")) === "true", "aria-pressed not true");
      await shot(page, "estop.png");
      const rest = await waitState(page, (s) => Math.hypot(s.qd[0], s.qd[1]) < 0.01, 5);
      check("arm_comes_to_rest", !!rest, "the arm still moves 5 s after the E-stop");
      report.estop.rest_after_s = rest ? Math.round((rest.t - before.t) * 1000) / 1000 : null;
    } else if (o.scenario === "enabling") {
      // Hold the handle's enabling switch (the space bar) while guiding into the view.
      await page.keyboard.down("Space");
      const held = await page.evaluate(() => window.srxTest.enabling()) && (await page.locator("#enabling").getAttribute("aria-pressed")) === "true";
      check("switch_held_on_the_page", held, "the page does not show the enabling switch held");
      const target = await page.evaluate(() => window.srxTest.fovCentrePlane());
      let peakForce = 0;
      const d = await dragTo(page, target, {
        timeoutS: 15,
        holdUntil: (s) => s.region === "robot" && s.x_valid,
        onHold: async (_p, s) => { if (s) peakForce = Math.max(peakForce, Math.hypot(s.f_e[0], s.f_e[1])); },
      });
      check("robot_region_reached", !!d.reached, `region robot not reached: ${d.regions.join(" > ")}`);
      report.force_at_entry_n = d.reached ? Math.round(Math.hypot(d.reached.f_e[0], d.reached.f_e[1]) * 10) / 10 : null;
      // Held on for 0.5 s after entry with the switch held (the hand that cannot let go at
      // once): the robot yields, it does not pull the arm away from the still hand.
      const atEntry = d.reached;
      const gap0 = atEntry && atEntry.hand_m ? dist(atEntry.r, atEntry.hand_m) : null;
      const heldFrom = Date.now();
      await shot(page, "enabling-held.png");
      await sleep(Math.max(0, 500 - (Date.now() - heldFrom)));
      const s2 = await state(page);
      const gap = s2.hand_m ? dist(s2.r, s2.hand_m) : null;
      report.yield = { t_entry: atEntry ? atEntry.t : null, t: s2.t, region: s2.region, gap_at_entry_m: gap0, gap_m: gap, safety: s2.safety, holder: s2.holder };
      check("robot_yields_to_the_held_hand", s2.region === "robot" && s2.safety === "enabled" && s2.holder === "you" && gap !== null && gap0 !== null && gap <= gap0 + 0.005, JSON.stringify(report.yield));
      // Let go: the switch opens as the hand does, then the hand is off the arm.
      await page.keyboard.up("Space");
      const released = await release(page);
      check("released", !!released && !(await page.evaluate(() => window.srxTest.enabling())) && (await page.locator("#enabling").getAttribute("aria-pressed")) === "false", "the arm or the switch is still held");
      const t0 = Date.now();
      const tracked = await waitState(page, (s) => s.x_valid && Math.hypot(s.error[0], s.error[1]) < 0.05, 5);
      report.tracked_after_s = tracked ? Math.round((Date.now() - t0) / 10) / 100 : null;
      check("tracks_within_5s_of_the_release", !!tracked, "the error stayed above 0.05 V for 5 s after the release");
      check("no_fault_on_release", (await state(page)).safety === "enabled", "the safety is not enabled after the release");
      await sleep(500);
      await shot(page, "enabling-released.png");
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
    if (o.scenario === "estop") {
      check("estop_fault_line_shown", end && end.faulted && /Estop/.test(end.outcome) && (await page.locator("#end-outcome").innerText()).includes("Estop"), `outcome ${report.outcome}`);
      check("estop_still_shown_at_the_end", (await page.evaluate(() => window.srxTest.estop())).shown && /EMERGENCY STOP/.test(banner), banner);
      await shot(page, "estop-end.png");
    } else if (o.scenario === "fault") {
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
