// The web-viewer test's browser: Debian's chromium, headless, software WebGL, driven by
// playwright-core. `node screenshot.js URL PREFIX` opens URL, then obeys one command a line
// on stdin and answers one JSON line on stdout:
//   shot NAME         -> {"shot": "PREFIX-NAME.png", "canvas": {...}, "errors": [...]}
//   click X Y         -> {"clicked": [X, Y]}
//   stop              -> closes the browser and exits
// It prints {"ready": ...} once the page has loaded.
const { chromium } = require('playwright-core');
const readline = require('readline');

(async () => {
  const [url, prefix] = process.argv.slice(2);
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
           '--disable-background-networking'],
  });
  const page = await browser.newPage({ viewport: { width: 1600, height: 1000 } });
  const errors = [];
  page.on('pageerror', e => errors.push(String(e).slice(0, 300)));
  await page.goto(url, { waitUntil: 'load' });
  console.log(JSON.stringify({ ready: await page.title() }));
  const lines = readline.createInterface({ input: process.stdin });
  for await (const line of lines) {
    const [cmd, ...args] = line.trim().split(/\s+/);
    if (cmd === 'shot') {
      const path = `${prefix}-${args[0]}.png`;
      await page.screenshot({ path });
      const canvas = await page.evaluate(() => {
        const c = document.querySelector('canvas');
        if (!c) return null;
        const r = c.getBoundingClientRect();
        return { width: r.width, height: r.height, pixels: [c.width, c.height] };
      });
      console.log(JSON.stringify({ shot: path, canvas, errors }));
    } else if (cmd === 'click') {
      await page.mouse.click(Number(args[0]), Number(args[1]));
      console.log(JSON.stringify({ clicked: [Number(args[0]), Number(args[1])] }));
    } else if (cmd === 'stop') {
      break;
    }
  }
  await browser.close();
})().catch(e => { console.error(String(e)); process.exit(1); });
