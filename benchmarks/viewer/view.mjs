// Drives Debian's Chromium (headless, WebGL through SwiftShader) with puppeteer-core for
// benchmarks/view_recording.py: opens rerun's web viewer, reports when the recording has
// loaded, then takes the screenshots it is asked for on stdin.
//
//   node view.mjs URL GRPC_PORT OUT_DIR WIDTHxHEIGHT TIMEOUT_S QUIET_S
//
// stdout, one JSON object a line: {"event": "started" | "loaded" | "shot" | "error", ...}.
// stdin, one line each: "shot NAME SETTLE_S CHANGE" (screenshot OUT_DIR/NAME.png once the
// page has not changed for SETTLE_S seconds; CHANGE = 1: first wait, up to TIMEOUT_S, for
// it to change: a new blueprint was sent) or "quit".
//
// "Loaded": the viewer streams the recording from rerun's gRPC server (port GRPC_PORT);
// Chromium's network events count its bytes, but the browser buffers them long before
// the viewer has ingested them, so bytes alone say little. The viewer draws everything
// on one canvas, so: loaded = the viewer reports the recording's views (its state, from
// the WebHandle's viewer_state()) and QUIET_S seconds of screenshots have not changed a
// pixel (the time panel and the plots grow while data comes in). The load time is that
// of the first of those unchanged screenshots.
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import readline from "node:readline";
import puppeteer from "puppeteer-core";

const [url, grpcPort, outDir, size, timeoutS, quietS] = process.argv.slice(2);
const [width, height] = size.split("x").map(Number);
const say = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const now = () => performance.now() / 1000;

const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), "ilc-mj-chromium-"));
const browser = await puppeteer.launch({
  executablePath: "/usr/bin/chromium",
  headless: true,
  userDataDir,
  args: [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    `--window-size=${width},${height}`,
  ],
});

async function main() {
  const page = await browser.newPage();
  await page.setViewport({ width, height });
  // The viewer logs its shader compiler's debug output (thousands of console.debug lines
  // at start-up); with a DevTools client attached (this script) each console call is
  // serialised to it, which took a third of the page's busy time (a CPU profile of a
  // 30-run recording: 8.9 of 22 s). A user's browser without DevTools open pays little
  // for them: drop them before the page's code runs.
  await page.evaluateOnNewDocument(() => {
    console.debug = () => {};
  });
  const warnings = [];
  page.on("console", (m) => {
    if (m.type() === "error" || m.type() === "warn") warnings.push(m.text().slice(0, 200));
  });
  const cdp = await page.createCDPSession();
  await cdp.send("Network.enable");
  const grpc = new Set();
  let bytes = 0;
  let firstByte = null;
  let lastByte = null;
  cdp.on("Network.requestWillBeSent", (e) => {
    if (new URL(e.request.url).port === grpcPort) grpc.add(e.requestId);
  });
  cdp.on("Network.dataReceived", (e) => {
    if (!grpc.has(e.requestId)) return;
    bytes += e.encodedDataLength || e.dataLength;
    lastByte = now();
    if (firstByte === null) firstByte = lastByte;
  });

  const t0 = now();
  await page.goto(url);
  await page.waitForFunction(() => window._handle !== undefined, { timeout: Number(timeoutS) * 1000 });
  say({ event: "started", app_s: now() - t0 });

  // Ping the page: its main thread runs the viewer, so a slow answer means it is busy.
  const ping = async () => {
    const p0 = now();
    await page.evaluate(() => window._handle.has_panicked());
    return now() - p0;
  };
  const deadline = t0 + Number(timeoutS);
  let previous = null;
  let stableSince = null;
  const changes = [];
  for (;;) {
    if (now() > deadline) {
      say({ event: "error", message: `not loaded after ${timeoutS} s`, bytes, warnings: warnings.slice(-5) });
      return 1;
    }
    await sleep(500);
    const state = await page.evaluate(() => Array.from(window._handle.viewer_state()));
    if (countViews(Uint8Array.from(state)) === 0) continue;
    const t = now();
    const shot = await page.screenshot({ encoding: "binary" });
    if (previous !== null && Buffer.compare(previous, shot) === 0) {
      if (t - stableSince >= Number(quietS)) break;
    } else {
      stableSince = t;
      changes.push(Math.round((t - t0) * 10) / 10);
    }
    previous = shot;
  }
  say({
    event: "loaded",
    load_s: stableSince - t0,
    first_byte_s: firstByte - t0,
    last_byte_s: lastByte - t0,
    bytes,
    changes,
    warnings: warnings.slice(-5),
  });

  const lines = readline.createInterface({ input: process.stdin });
  for await (const line of lines) {
    const [cmd, name, settle, change] = line.trim().split(/\s+/);
    if (cmd === "quit") break;
    if (cmd !== "shot") continue;
    // A new blueprint is ingested like data (a bench's takes a while): wait for the page
    // to change, then until it has not changed for SETTLE_S seconds.
    const start = now();
    let last = await page.screenshot({ encoding: "binary" });
    let since = now();
    let changed = change !== "1";
    while (now() - start < Number(timeoutS)) {
      await sleep(500);
      const shot = await page.screenshot({ encoding: "binary" });
      if (Buffer.compare(shot, last) !== 0) {
        changed = true;
        since = now();
        last = shot;
      } else if (changed && now() - since >= Number(settle)) break;
    }
    if (!changed) warnings.push(`${name}: the page did not change in ${timeoutS} s`);
    const file = path.join(outDir, `${name}.png`);
    fs.writeFileSync(file, last);
    say({ event: "shot", name, path: file, wait_s: now() - start, changed });
  }
  return 0;
}

// The views of the viewer's GetStateResponse (a protobuf message; repeated field 5 holds
// one entry per view of the active blueprint): counted by walking its top-level fields.
function countViews(buf) {
  let i = 0;
  let views = 0;
  const varint = () => {
    let r = 0;
    let m = 1;
    for (;;) {
      const b = buf[i++];
      r += (b & 0x7f) * m;
      m *= 128;
      if (!(b & 0x80)) return r;
    }
  };
  while (i < buf.length) {
    const key = varint();
    const wire = key % 8;
    if (wire === 0) varint();
    else if (wire === 1) i += 8;
    else if (wire === 5) i += 4;
    else if (wire === 2) {
      const n = varint();
      i += n;
      if (Math.floor(key / 8) === 5) views += 1;
    } else return views;
  }
  return views;
}

let code = 1;
try {
  code = await main();
} catch (err) {
  say({ event: "error", message: String(err) });
} finally {
  await browser.close();
  fs.rmSync(userDataDir, { recursive: true, force: true });
}
process.exit(code);
