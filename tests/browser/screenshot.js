// The web-viewer test's browser: Debian's chromium, headless, software WebGL, driven by
// playwright-core. `node screenshot.js URL PREFIX` opens URL, then obeys one command a line
// on stdin and answers one JSON line on stdout:
//   shot NAME MS      -> {"shot": "PREFIX-NAME.png", "canvas": {...}, "errors": [...], "ms": N}
//                        or, if the page did not give a screenshot within MS milliseconds
//                        (a loaded machine), {"late": MS, "errors": [...]}: the caller decides
//                        whether to ask again
//   click X Y         -> {"clicked": [X, Y]}
//   stop              -> closes the browser and exits
// It prints {"ready": ...} once the page has loaded.
const { chromium, errors: pwErrors } = require('playwright-core');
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
      const ms = Number(args[1] || 30000);
      const t0 = Date.now();
      try {
        await page.screenshot({ path, timeout: ms });
      } catch (e) {
        if (!(e instanceof pwErrors.TimeoutError)) throw e;
        console.log(JSON.stringify({ late: ms, errors }));
        continue;
      }
      const took = Date.now() - t0;
      const canvas = await page.evaluate(() => {
        const c = document.querySelector('canvas');
        if (!c) return null;
        const r = c.getBoundingClientRect();
        return { width: r.width, height: r.height, pixels: [c.width, c.height] };
      });
      console.log(JSON.stringify({ shot: path, canvas, errors, ms: took }));
    } else if (cmd === 'click') {
      await page.mouse.click(Number(args[0]), Number(args[1]));
      console.log(JSON.stringify({ clicked: [Number(args[0]), Number(args[1])] }));
    } else if (cmd === 'stop') {
      break;
    }
  }
  await browser.close();
})().catch(e => { console.error(String(e)); process.exit(1); });
