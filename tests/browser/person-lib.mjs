// Helpers for driving the person page in headless Chromium (playwright-core): launch, open,
// press Start, drag the end effector with the mouse, place it to the millimetre, wait on the
// state. Every function takes the playwright `page`; positions are metres in the base frame.
// Used by person.mjs; a test that adds to the guiding (e.g. holding an enabling button while it
// drags) calls dragTo / placeAt with `onHold`/`beforeGrab` hooks.

import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { chromium } from "playwright-core";

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
export const state = (page) => page.evaluate(() => window.srxTest && window.srxTest.lastState());
export const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1]);

/** Launches Debian's Chromium headless with a 1280x860 viewport; returns {ctx, page, close, pageErrors, foreign}. */
export async function launch(chromiumPath = "/usr/bin/chromium", url = null) {
  const userData = fs.mkdtempSync(path.join(os.tmpdir(), "srx-person-"));
  const ctx = await chromium.launchPersistentContext(userData, {
    executablePath: chromiumPath,
    headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync"],
    viewport: { width: 1280, height: 860 },
  });
  const page = ctx.pages()[0] || (await ctx.newPage());
  const pageErrors = [], foreign = [];
  page.on("pageerror", (e) => pageErrors.push(String(e.message || e)));
  // (A refused reconnect once the server has gone is the browser's own console line, not the page's.)
  page.on("console", (m) => { if (m.type() === "error" && !/WebSocket connection to .* failed/.test(m.text())) pageErrors.push(`console: ${m.text()}`); });
  if (url) {
    const origin = new URL(url).origin;
    page.on("request", (r) => {
      const u = r.url();
      if (!u.startsWith(origin) && !u.startsWith(origin.replace(/^http/, "ws")) && !u.startsWith("data:")) foreign.push(u);
    });
  }
  const close = async () => { await ctx.close().catch(() => {}); fs.rmSync(userData, { recursive: true, force: true }); };
  return { ctx, page, close, pageErrors, foreign };
}

/** Polls `pred(state)` every 40 ms until it is true (returns that state) or `timeoutS` passes (returns null). */
export async function waitState(page, pred, timeoutS) {
  const until = Date.now() + timeoutS * 1000;
  while (Date.now() < until) {
    const st = await state(page);
    if (st && pred(st)) return st;
    await sleep(40);
  }
  return null;
}

/** Opens the page (retrying while the server is not up yet) and waits for its first state. */
export async function openPage(page, url, timeoutS = 30) {
  const until = Date.now() + timeoutS * 1000;
  for (;;) {
    try { await page.goto(url, { waitUntil: "load", timeout: 5000 }); break; } catch (e) {
      if (Date.now() > until) throw e;
      await sleep(200);
    }
  }
  await page.waitForFunction(() => window.srxTest && window.srxTest.lastState() !== null, null, { timeout: timeoutS * 1000 });
  return state(page);
}

/** Clicks the page's Start button (as a person would) and waits until the run runs. */
export async function pressStart(page, timeoutS = 10) {
  await page.locator("#start-btn").click({ timeout: timeoutS * 1000 });
  const st = await waitState(page, (s) => s.phase === "running", timeoutS);
  if (!st) throw new Error("after Start the run did not begin");
  return st;
}

const toScreen = (page, p) => page.evaluate(([x, y]) => window.srxTest.planeToScreen(x, y), p);

/**
 * Grabs the end effector with the mouse and drags it to `target` [m] in `steps` moves over about
 * `dragS` seconds, then holds the mouse there until `holdUntil(state)` is true or `timeoutS` passes.
 * The mouse stays down: call `release(page)` (or pass {release: true}). Hooks: `beforeGrab(page)`
 * runs just before the mouse goes down, `onHold(page, state)` on every poll while holding.
 * Returns {reached: state or null, regions: [...], heldSeen}.
 */
export async function dragTo(page, target, opts = {}) {
  const { steps = 20, dragS = 1.6, timeoutS = 15, holdUntil = () => true, beforeGrab, onHold, release: rel = false } = opts;
  const ee = await page.evaluate(() => window.srxTest.eeScreenPos());
  const tgt = await toScreen(page, target);
  if (!ee || !tgt) throw new Error("the page has not drawn the arm");
  if (beforeGrab) await beforeGrab(page);
  await page.mouse.move(ee.x, ee.y);
  await page.mouse.down();
  const regions = [];
  let heldSeen = false;
  const seen = (st) => {
    if (!st) return;
    if (regions[regions.length - 1] !== st.region) regions.push(st.region);
    if (st.holder === "you") heldSeen = true;
  };
  for (let i = 1; i <= steps; i++) {
    const f = i / steps;
    await page.mouse.move(ee.x + (tgt.x - ee.x) * f, ee.y + (tgt.y - ee.y) * f);
    await sleep((dragS * 1000) / steps);
    if (i % 5 === 0) seen(await state(page));
  }
  const started = Date.now();
  let reached = null;
  while (Date.now() - started < timeoutS * 1000) {
    const st = await state(page);
    seen(st);
    if (onHold) await onHold(page, st);
    if (st && holdUntil(st)) { reached = st; break; }
    await sleep(40);
  }
  if (rel) await release(page);
  return { reached, regions, heldSeen };
}

/** Lets go of the mouse and waits until nobody holds the arm. */
export async function release(page) {
  await page.mouse.up();
  return waitState(page, (s) => s.holder === "none" && !s.hand_m, 2);
}

/**
 * Places the end effector within `tolM` of `target` and keeps it there for `holdS`: drags there,
 * then, the mouse held still (the page's grip goes fine and firm), corrects by what it sees, as a
 * person looking at the "to r_d" figure does: each correction moves the pointer by the miss in
 * screen pixels divided by the fine scale. Returns {ok, miss_m, corrections, trace}.
 */
export async function placeAt(page, target, opts = {}) {
  const { tolM = 0.0015, holdS = 1.5, timeoutS = 20, onHold } = opts;
  await dragTo(page, target, { ...opts, timeoutS: 0.3, holdUntil: () => false });
  const fineScale = 0.25;
  let pointer = await toScreen(page, target);
  const until = Date.now() + timeoutS * 1000;
  let insideSince = null, corrections = 0, last = null;
  const trace = [];
  while (Date.now() < until) {
    await sleep(150);
    const st = await state(page);
    if (onHold) await onHold(page, st);
    last = st;
    const miss = dist(st.r, target);
    trace.push(Math.round(miss * 1e5) / 100);
    if (miss < tolM) {
      insideSince = insideSince || Date.now();
      if (Date.now() - insideSince >= holdS * 1000) return { ok: true, miss_m: miss, corrections, trace };
      continue;
    }
    insideSince = null;
    const speed = Math.hypot(st.qd[0], st.qd[1]);
    if (speed > 0.02) continue; // still moving: look again
    const fine = await page.evaluate(() => window.srxTest.fine());
    const a = await toScreen(page, st.r), b = await toScreen(page, target);
    const k = fine ? 1 / fineScale : 1;
    pointer = { x: pointer.x + (b.x - a.x) * k * 0.7, y: pointer.y + (b.y - a.y) * k * 0.7 };
    await page.mouse.move(pointer.x, pointer.y, { steps: 2 });
    corrections++;
    await sleep(500); // let the grip firm up at the new point (it relaxes when the pointer moves)
  }
  return { ok: false, miss_m: last ? dist(last.r, target) : null, corrections, trace };
}

/** The placed labels of a canvas that overlap one another (pairs of texts), from the last frame drawn. */
export async function overlappingLabels(page, canvas = "arm") {
  const rects = await page.evaluate((c) => window.srxTest.labelRects(c), canvas);
  const out = [];
  const area = (a, b) => {
    const dx = Math.min(a[0] + a[2], b[0] + b[2]) - Math.max(a[0], b[0]);
    const dy = Math.min(a[1] + a[3], b[1] + b[3]) - Math.max(a[1], b[1]);
    return dx > 0 && dy > 0 ? dx * dy : 0;
  };
  for (let i = 0; i < rects.length; i++)
    for (let j = i + 1; j < rects.length; j++)
      if ((!rects[i].fixed || !rects[j].fixed) && area(rects[i].rect, rects[j].rect) > 4) out.push([rects[i].text, rects[j].text]);
  return { overlaps: out, labels: rects.map((r) => r.text) };
}
