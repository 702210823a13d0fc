"""The README's and docs' pictures of the live view and of a rerun recording, taken in
headless Chromium (Debian's `chromium`):

    python scripts/screenshots.py [--out docs/img] [--seconds 20]

1. `reactor run --view` on the bundled clip (humanoid, looped, the model in its worker):
   the page after --seconds of the session -> OUT/live_view.png;
2. the same session's recording as a rerun recording (`reactor replay --rrd`), opened in
   rerun's web viewer (`rerun --web-viewer`) -> OUT/rerun_viewer.png.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from chromium_util import Chromium, wait_http  # noqa: E402

CLIP = "controller/data/demo_actor.h5"
KEYS = ["S001C001P005R143A023", "S001C001P005R019A058", "S001C001P005R121A050"]
DISMISS = ("[...document.querySelectorAll('button')].filter(b => b.closest('.mantine-Notification-root'))"
           ".forEach(b => b.click())")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(c: Chromium, js: str, timeout: float = 240.0) -> None:
    end = time.monotonic() + timeout
    while not c.evaluate(js):
        if time.monotonic() > end:
            raise TimeoutError(js)
        time.sleep(0.5)


def live_view(out: Path, rec: Path, seconds: float) -> None:
    port = free_port()
    cmd = [sys.executable, "-m", "controller.cli", "run", "--source", CLIP, "--loop", "--robot", "humanoid",
           "--rt-priority", "0", "--seconds", "600", "--view", f"127.0.0.1:{port}", "--record", str(rec)]
    for k in KEYS:
        cmd += ["--key", k]
    p = subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL)
    try:
        wait_http(f"http://127.0.0.1:{port}", timeout=240)
        with Chromium(1280, 760, timeout=120) as c:
            c.open(f"http://127.0.0.1:{port}")
            wait_for(c, "document.body.innerText.includes('RUNNING')")
            time.sleep(seconds)
            c.evaluate(DISMISS)
            time.sleep(2.0)
            c.screenshot().save(out)
    finally:
        p.send_signal(signal.SIGTERM)
        p.wait(60)
    print(f"wrote {out}")


def rerun_viewer(out: Path, rec: Path, tmp: Path, seconds: float) -> None:
    rrd = tmp / "session.rrd"
    subprocess.run([sys.executable, "-m", "controller.cli", "replay", str(rec), "--rrd", str(rrd)], cwd=ROOT,
                   env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    web, grpc = free_port(), free_port()
    rerun = Path(sys.executable).with_name("rerun")
    p = subprocess.Popen([str(rerun), "--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
                          "--port", str(grpc), "--renderer", "webgl", str(rrd)],
                         env={**os.environ, "BROWSER": "true"}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)  # `rerun` runs the viewer binary as a child: stop both
    try:
        wait_http(f"http://127.0.0.1:{web}", timeout=120)
        with Chromium(1400, 800, timeout=120) as c:
            c.open(f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy&renderer=webgl")
            time.sleep(seconds)
            c.screenshot().save(out)
    finally:
        os.killpg(p.pid, signal.SIGTERM)
        p.wait(30)
    print(f"wrote {out}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "docs" / "img"), help="folder for the PNGs")
    ap.add_argument("--seconds", type=float, default=20.0, help="session time before the screenshot")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "session.jsonl"
        live_view(out / "live_view.png", rec, a.seconds)
        rerun_viewer(out / "rerun_viewer.png", rec, Path(tmp), 40.0)


if __name__ == "__main__":
    main()
