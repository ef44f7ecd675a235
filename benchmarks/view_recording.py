"""Opens a rerun recording in rerun's own web viewer, headless, and screenshots chosen tabs.

    python benchmarks/view_recording.py RECORDING.rrd [--tab srv02_rigid/sine ...]
                                        [--out DIR] [--size 1600x1000] [--timeout 900]

Serves RECORDING.rrd with the rerun CLI of this environment (``rerun --serve-web``: a
web viewer and a gRPC server, both on 127.0.0.1), opens the viewer in Debian's headless
Chromium (WebGL through SwiftShader) driven by puppeteer-core (``benchmarks/viewer/``;
install it once with ``npm ci --prefix benchmarks/viewer``: it downloads no browser),
waits until the recording has loaded and prints the load time, then saves
``DIR/open.png`` (the recording as it opens) and one ``DIR/<tab>.png`` per ``--tab``.

A tab is a task's tab of a bench's or compare's overview (``srv02_rigid/sine``, under a
condition set ``"srv02_rigid/sine [noise]"``), or a run's tab of a run's own recording
(``ilc-mj run --rrd``, ``ilc-mj report DIR --run-recordings --run …``: ``"srv02_rigid/sine
· pd"``), or its entity path. To show it, the script sends the viewer the recording's own
blueprint (rebuilt from the recording, :func:`ilc_mj.bench.rrlog.recording_blueprint`) with
that tab active, through the same gRPC server. Only recordings written by this version of
``ilc_mj.bench.rrlog`` can be switched so; any recording can be timed and shot on open.

Needs ``chromium`` (``apt-get install chromium``) and node >= 18.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "disable")

from ilc_mj.bench import rrlog  # noqa: E402

HERE = Path(__file__).resolve().parent
VIEWER = HERE / "viewer"
CHROMIUM = Path("/usr/bin/chromium")


def free_port() -> int:
    """Returns a TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float) -> None:
    """Waits until ``url`` answers (the web viewer's server is up)."""
    end = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            if time.monotonic() > end:
                raise SystemExit(f"view_recording: no web viewer at {url} after {timeout:.0f} s") from None
            time.sleep(0.2)


def shot_name(tab: str) -> str:
    """A file stem for a tab: ``srv02_rigid_sine__pd``."""
    return re.sub(r"[^A-Za-z0-9]+", "_", tab.replace("·", "__")).strip("_") or "tab"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path)
    parser.add_argument(
        "--tab", action="append", default=[], help="a task's (or a run's) tab to screenshot (repeat)"
    )
    parser.add_argument("--out", type=Path, default=Path("results/viewer"), help="screenshot directory")
    parser.add_argument("--size", default="1600x1000", help="browser window, WIDTHxHEIGHT px")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds to wait for the load")
    parser.add_argument(
        "--quiet", type=float, default=5.0, help="seconds of an unchanged page that mean loaded"
    )
    parser.add_argument(
        "--settle", type=float, default=4.0, help="seconds of an unchanged page before a screenshot"
    )
    args = parser.parse_args(argv)
    # A SIGTERM (timeout, kill) unwinds like Ctrl-C, so the servers below are stopped.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))

    if not args.recording.is_file():
        raise SystemExit(f"view_recording: {args.recording}: no such file")
    if not CHROMIUM.is_file():
        raise SystemExit("view_recording: /usr/bin/chromium missing: apt-get install -y chromium")
    if not (VIEWER / "node_modules" / "puppeteer-core").is_dir():
        raise SystemExit(f"view_recording: puppeteer-core missing: npm ci --prefix {VIEWER}")
    node = shutil.which("node")
    if node is None:
        raise SystemExit("view_recording: node missing (node >= 18)")
    # Check every tab before the (slow) load, so a typo fails at once.
    blueprints = {tab: rrlog.recording_blueprint(args.recording, active=tab) for tab in args.tab}
    args.out.mkdir(parents=True, exist_ok=True)

    grpc_port, web_port = free_port(), free_port()
    grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    viewer_url = f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(grpc_url, safe='')}"
    size_mb = args.recording.stat().st_size / 1e6
    print(f"{args.recording}: {size_mb:.1f} MB; serving on 127.0.0.1:{web_port} (gRPC {grpc_port})")
    log = tempfile.TemporaryFile()
    server = subprocess.Popen(
        [
            *(sys.executable, "-m", "rerun"),
            "--serve-web",
            *("--bind", "127.0.0.1"),
            *("--port", str(grpc_port)),
            *("--web-viewer-port", str(web_port)),
            "--hide-welcome-screen",
            str(args.recording),
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # `python -m rerun` runs the rerun binary as a child: stop both
    )
    browser = None
    try:
        wait_http(f"http://127.0.0.1:{web_port}/", 60)
        browser = subprocess.Popen(
            [
                node,
                str(VIEWER / "view.mjs"),
                viewer_url,
                str(grpc_port),
                str(args.out.resolve()),
                args.size,
                str(args.timeout),
                str(args.quiet),
            ],
            cwd=VIEWER,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

        def event() -> dict:
            line = browser.stdout.readline()
            if not line:
                raise SystemExit("view_recording: the browser script ended early")
            e = json.loads(line)
            if e["event"] == "error":
                raise SystemExit(f"view_recording: {e['message']}")
            return e

        def shoot(name: str, change: bool) -> Path:
            browser.stdin.write(f"shot {name} {args.settle} {int(change)}\n")
            browser.stdin.flush()
            e = event()
            note = "" if e["changed"] else " (the page did not change: is the tab in the recording?)"
            print(f"  screenshot {e['path']} after {e['wait_s']:.1f} s{note}")
            return Path(e["path"])

        started = event()
        print(f"viewer started in {started['app_s']:.1f} s")
        loaded = event()
        print(
            f"loaded in {loaded['load_s']:.1f} s from opening the page ({loaded['bytes'] / 1e6:.1f} MB "
            f"received from {loaded['first_byte_s']:.1f} s to {loaded['last_byte_s']:.1f} s)"
        )
        print(f"  the page changed at {loaded['changes']} s")
        for w in loaded.get("warnings", []):
            print(f"  viewer: {w}")
        shoot("open", change=False)
        views = rrlog.recording_views(args.recording)
        shown = views[0] if views else None  # the tab the recording opens on
        for tab, bp in blueprints.items():
            rrlog.send_blueprint(grpc_url, args.recording, bp)
            wanted = rrlog.find_view(views, tab)
            shoot(shot_name(tab), change=wanted != shown)
            shown = wanted
        browser.stdin.write("quit\n")
        browser.stdin.flush()
        browser.wait(timeout=60)
    finally:
        if browser is not None and browser.poll() is None:
            browser.terminate()
            browser.wait(timeout=30)
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
        log.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
