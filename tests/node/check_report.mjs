// Checks a dataset report page (examples/run-dataset.sh's report.html) in headless Chromium, opened
// from disk as a person would open it:
//   node check_report.mjs REPORT.html MESH...   (MESH: the mesh names the table must hold, in list
//                                                order; the first one's 3D view is opened)
// Checks: the page loads with no console error, no page error and no request other than file: and
// data: URLs; one table row per mesh, with those names, in list order; a click on a numeric
// column's header (faces in, which failure rows lack; seconds) sorts the rows by it, a second
// click reverses them, empty cells last both times; the first mesh's 3D view loads, and a
// screenshot of its canvas has a drawn mesh in both halves (input and output): several colours and
// pixels other than the background; a mouse drag on the input's half changes both halves (one
// camera). One line per check; exit 1 when one fails.
// Environment: CHROMIUM (default /usr/bin/chromium), SCREENSHOT=FILE.png keeps the canvas picture.
import { chromium } from 'playwright-core';
import { existsSync, writeFileSync } from 'node:fs';
import { resolve } from 'node:path';
import { pathToFileURL } from 'node:url';

const [report, ...names] = process.argv.slice(2);
if (!report || names.length === 0) {
  console.error('usage: node check_report.mjs REPORT.html MESH...');
  process.exit(2);
}
const SORT_KEYS = ['ref_faces', 'seconds'];

let failed = 0;
function check(ok, what, detail = '') {
  console.log(`${ok ? 'ok' : 'FAIL'}: ${what}${detail ? ` (${detail})` : ''}`);
  if (!ok) failed++;
  return ok;
}

// Pixels of a PNG's left and right halves (a margin left out): how many distinct colours, and the
// fraction that differs from the background (the colour of the half's top-left corner).
async function halves(page, png) {
  return page.evaluate(async (base64) => {
    const image = new Image();
    image.src = `data:image/png;base64,${base64}`;
    await image.decode();
    const canvas = document.createElement('canvas');
    canvas.width = image.width;
    canvas.height = image.height;
    const context = canvas.getContext('2d');
    context.drawImage(image, 0, 0);
    const half = Math.floor(image.width / 2);
    return [0, half].map((x0) => {
      const margin = 4;
      const width = half - 2 * margin, height = image.height - 2 * margin;
      const { data } = context.getImageData(x0 + margin, margin, width, height);
      const colours = new Set();
      let other = 0, silhouette = 0;  // silhouette: a digest of where the mesh is, whatever its shading
      for (let i = 0; i < data.length; i += 4) {
        const rgb = (data[i] << 16) | (data[i + 1] << 8) | data[i + 2];
        colours.add(rgb);
        const drawn = Math.abs(data[i] - data[0]) + Math.abs(data[i + 1] - data[1]) + Math.abs(data[i + 2] - data[2]) > 12;
        if (drawn) other++;
        silhouette = (silhouette * 31 + (drawn ? i + 1 : 0)) >>> 0;
      }
      return { colours: colours.size, drawn: other / (width * height), silhouette };
    });
  }, png.toString('base64'));
}

const path = resolve(report);
if (!check(existsSync(path), `${path} exists`)) process.exit(1);
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
// Software WebGL (SwiftShader through ANGLE): headless Chromium on a machine with no GPU.
const browser = await chromium.launch({
  executablePath,
  headless: true,
  args: ['--use-gl=angle', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
});
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  const errors = [];
  const outside = [];
  page.on('console', (message) => { if (message.type() === 'error') errors.push(`console: ${message.text()}`); });
  page.on('pageerror', (error) => errors.push(`page error: ${error.message}`));
  page.on('request', (request) => {
    const url = request.url();
    if (!url.startsWith('file:') && !url.startsWith('data:')) outside.push(url);
  });
  await page.goto(pathToFileURL(path).href, { waitUntil: 'load' });

  // One row per mesh, named as given.
  const shown = await page.$$eval('#mm-table tbody tr', (rows) => rows.map((tr) => tr.querySelector('.name').textContent));
  check(shown.length === names.length, `${names.length} rows`, `found ${shown.length}`);
  check(JSON.stringify(shown) === JSON.stringify(names), 'the rows are the given meshes, in list order', JSON.stringify(shown));

  // Sorting by numeric columns, then the other way: faces in (failure rows have none: empty
  // cells), seconds (every row has it).
  const sortedAs = (list, direction) => {
    const full = list.filter((v) => v !== '').map(Number);
    const emptyLast = list.slice(full.length).every((v) => v === '');
    const ordered = full.every((v, i) => i === 0 || direction * (v - full[i - 1]) >= 0);
    return emptyLast && ordered;
  };
  for (const key of SORT_KEYS) {
    const column = await page.$$eval('#mm-table thead th', (cells, k) => cells.findIndex((th) => th.dataset.key === k), key);
    if (!check(column >= 0, `column ${key} present`)) continue;
    const values = () => page.$$eval('#mm-table tbody tr', (rows, c) => rows.map((tr) => tr.cells[c].dataset.v), column);
    const before = await values();
    const header = page.locator('#mm-table thead th').nth(column);
    await header.click();
    const up = await values();
    check(sortedAs(up, 1) && up.filter((v) => v !== '').length >= 2, `sorted by ${key}, ascending, empty last`, up.join(' '));
    check(JSON.stringify([...up].sort()) === JSON.stringify([...before].sort()), `sorting by ${key} keeps the rows`);
    await header.click();
    const down = await values();
    check(sortedAs(down, -1), `sorted by ${key}, descending, empty last`, down.join(' '));
    const full = down.filter((v) => v !== '');
    check(Number(full[0]) > Number(full[full.length - 1]), `the second click on ${key} reversed the order`);
  }

  // The first mesh's 3D view: both halves drawn.
  const index = await page.$$eval('#mm-table tbody tr', (rows, name) => rows.findIndex((tr) => tr.dataset.name === name), names[0]);
  const row = page.locator('#mm-table tbody tr').nth(Math.max(index, 0));
  const button = row.locator('button.view');
  if (check(await button.count() === 1, `${names[0]} has a 3D view button`)) {
    await button.click();
    const viewer = page.locator('#mm-viewer');
    await page.waitForFunction(() => ['ready', 'error'].includes(document.getElementById('mm-viewer').dataset.state),
      null, { timeout: 60000 }).catch(() => {});
    const state = await viewer.getAttribute('data-state');
    const status = await page.locator('#mm-status').textContent();
    check(state === 'ready', 'the 3D view loaded', `state ${state}: ${status}`);
    check(await viewer.getAttribute('data-input') === 'shown' && await viewer.getAttribute('data-output') === 'shown',
      'the 3D view shows input and output');
    await page.evaluate(() => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done))));
    const png = await page.locator('#mm-canvas').screenshot();
    if (process.env.SCREENSHOT) writeFileSync(process.env.SCREENSHOT, png);
    const [input, output] = await halves(page, png);
    for (const [side, figures] of [['input', input], ['output', output]]) {
      check(figures.colours >= 16 && figures.drawn >= 0.02, `the ${side} view is drawn`,
        `${figures.colours} colours, ${(100 * figures.drawn).toFixed(1)}% of the pixels not background`);
    }
    // Orbiting (a drag on the input's half) turns both views: they share the camera.
    const box = await page.locator('#mm-canvas').boundingBox();
    await page.mouse.move(box.x + box.width / 4, box.y + box.height / 2);
    await page.mouse.down();
    await page.mouse.move(box.x + box.width / 4 + 120, box.y + box.height / 2 + 40, { steps: 6 });
    await page.mouse.up();
    await page.evaluate(() => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done))));
    const [input2, output2] = await halves(page, await page.locator('#mm-canvas').screenshot());
    check(input2.silhouette !== input.silhouette && output2.silhouette !== output.silhouette, 'a drag on one view turns both');
    await page.locator('#mm-close').click();
    check(await viewer.isHidden(), 'the 3D view closes');
  }

  check(errors.length === 0, 'no console or page errors', errors.join(' | '));
  check(outside.length === 0, 'no request other than file: and data:', outside.join(' '));
} finally {
  await browser.close();
}
if (failed) {
  console.log(`${failed} check(s) failed`);
  process.exit(1);
}
console.log('report page: all checks passed');
