// Open a `laminate view` page in Debian's chromium (headless, SwiftShader WebGL) and report what it drew.
// Usage: node view_check.mjs PAGE.html [CHROMIUM]  ->  JSON on stdout:
//   {ready, status, errors: [...], requests: [...], shots: {pose, flat, layer_off}: base64 PNG of the canvas}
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
