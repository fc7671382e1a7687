// Lichtblick in Debian's chromium (Playwright): open pass-<encoding>.mcap and layout.json of the server on
// 127.0.0.1:<port> by URL (?ds=remote-file&layoutUrl=...), wait for the plots to load, seek into the tracked
// window (60 % of the timeline), screenshot; then the Topics tab (each topic's schema, rate and count), screenshot;
// print the page's text and its errors.   node drive.js PLAYWRIGHT_CORE ENCODING OUT_PREFIX PORT
const [, , playwright, encoding, out, port] = process.argv;
const { chromium } = require(playwright);
(async () => {
  const browser = await chromium.launch({
    executablePath: "/usr/bin/chromium",
    args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
      "--disable-component-update", "--disable-sync", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"],
  });
  const page = await browser.newPage({ viewport: { width: 1600, height: 1000 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => { if (m.type() === "error" && !/ERR_NAME_NOT_RESOLVED|defaultProps/.test(m.text())) errors.push(m.text()); });
  const base = `http://127.0.0.1:${port}`;
  const t0 = Date.now();
  await page.goto(`${base}/?ds=remote-file&ds.url=${encodeURIComponent(`${base}/pass-${encoding}.mcap`)}` +
    `&layoutUrl=${encodeURIComponent(`${base}/layout.json`)}`, { waitUntil: "load", timeout: 120000 });
  await page.waitForTimeout(90000);
  const box = await page.locator("body").boundingBox();
  await page.mouse.click(box.width * 0.6, 942);  // the playback scrubber, 60 % along
  await page.waitForTimeout(15000);
  await page.screenshot({ path: `${out}-seek.png` });
  await page.getByText("Topics", { exact: true }).first().click().catch(() => {});
  await page.waitForTimeout(2000);
  await page.screenshot({ path: `${out}-topics.png` });
  const text = (await page.innerText("body")).replace(/\s+/g, " ");
  console.log(`${encoding}: ${(Date.now() - t0) / 1000}s; body: ${text.slice(0, 900)}`);
  console.log(`errors (${errors.length}):`); for (const e of errors.slice(0, 20)) console.log(e.slice(0, 300));
  await browser.close();
})().catch((e) => { console.error(e); process.exit(1); });
