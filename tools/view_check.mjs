// Open a `laminate view` page in Debian's chromium (headless, SwiftShader WebGL) and report what it drew.
// Usage: node view_check.mjs PAGE.html [CHROMIUM]  ->  JSON on stdout:
//   {ready, status, errors: [...], requests: [...], shots: {pose, flat, layers_off, driver_lo, driver_hi,
//    both}: base64 PNG of the canvas, drivers: [{name, min, max}], hinge_angles: {after each driver move}}
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { pathToFileURL } from 'node:url';

const page_path = resolve(process.argv[2]);
const executablePath = process.argv[3] || '/usr/bin/chromium';
const profile = mkdtempSync(join(tmpdir(), 'view-check-'));
const args = ['--headless', '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
              '--disable-background-networking', '--disable-component-update', '--disable-sync',
              '--no-first-run', `--user-data-dir=${profile}`];
const out = { errors: [], requests: [], shots: {} };
let browser;
try {
  // launchPersistentContext: Playwright passes --user-data-dir itself, from this folder.
  const context = await chromium.launchPersistentContext(profile, {
    executablePath, headless: true, args: args.filter(a => !a.startsWith('--user-data-dir')),
    viewport: { width: 1400, height: 900 } });
  browser = context;
  const page = context.pages()[0] || await context.newPage();
  page.on('pageerror', e => out.errors.push(String(e)));
  page.on('console', m => { if (m.type() === 'error') out.errors.push(m.text()); });
  page.on('request', r => { if (!/^(file|data|blob):/.test(r.url())) out.requests.push(r.url()); });
  await page.goto(pathToFileURL(page_path).href);
  await page.waitForSelector('body[data-ready]', { timeout: 60000 });
  out.ready = await page.getAttribute('body', 'data-ready');
  out.status = await page.textContent('#status');
  out.hinge_rows = await page.locator('#hinges tbody tr').count();
  out.layer_toggles = await page.locator('#layers input[type=checkbox]').count();
  out.collision_rows = await page.locator('#collisions tbody tr.collides').count();
  const canvas = page.locator('#model');
  const shot = async () => (await canvas.screenshot()).toString('base64');
  out.shots.pose = await shot();
  await page.locator('#fold').fill('0');
  out.slider_text = await page.textContent('#fold-value');
  out.shots.flat = await shot();
  await page.locator('#fold').fill('1000');
  // Each driver slider to either end of its path, and (with two or more) two at once.
  const sliders = page.locator('#drivers input[type=range]');
  out.drivers = [];
  out.hinge_angles = {};
  const angles = async () => Object.fromEntries(await page.$$eval('#hinges tbody tr',
    rows => rows.map(r => [r.children[0].textContent, Number(r.children[2].textContent)])));
  for (let i = 0; i < await sliders.count(); i++) {
    const s = sliders.nth(i);
    const name = await s.getAttribute('data-driver');
    const lo = Number(await s.getAttribute('min')), hi = Number(await s.getAttribute('max'));
    out.drivers.push({ name, min: lo, max: hi, value: Number(await s.inputValue()) });
    for (const [end, v] of [['lo', lo + 0.25 * (hi - lo)], ['hi', hi - 0.25 * (hi - lo)]]) {
      await s.fill(String(v));
      out.hinge_angles[`${name}:${end}`] = await angles();
      if (i === 0) out.shots[`driver_${end}`] = await shot();
    }
    if (i === 1) {
      await sliders.nth(0).fill(String(out.drivers[0].min + 0.3 * (out.drivers[0].max - out.drivers[0].min)));
      out.hinge_angles.both = await angles();
      out.solve_note = await page.textContent('#solve-note');
      out.shots.both = await shot();
    }
  }
  await page.locator('#fold').fill('1000');
  const toggles = page.locator('#layers input[type=checkbox]');
  for (let i = 0; i < await toggles.count(); i++) await toggles.nth(i).uncheck();
  out.shots.layers_off = await shot();
} catch (e) {
  out.errors.push('harness: ' + String(e));
} finally {
  if (browser) await browser.close();
  rmSync(profile, { recursive: true, force: true });
}
process.stdout.write(JSON.stringify(out));
