"""`camera:N` and `video:FILE` sources: the capture process (controller/capture, in the
capture environment) started as a child, streaming the controller's UDP frames to a port
of this process's own; what it says (status lines) goes to stderr as it comes."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from collections import deque

from controller.capture.env import ROOT, capture_python
from controller.errors import ControllerError
from controller.sources.udp import UdpSource


class CaptureSource(UdpSource):
    def __init__(self, kind: str, what: str, clock=None, extra: list[str] | None = None,
                 start_timeout: float = 120.0):
        python = capture_python()
        super().__init__("127.0.0.1", 0, clock=clock)
        port = self.address[1]
        self.name = f"{kind}:{what}"
        arg = ["--camera", what] if kind == "camera" else ["--video", what, "--end"]
        cmd = [str(python), "-m", "controller.cli", "capture", *arg, "--to", f"127.0.0.1:{port}",
               *(extra or [])]
        self._said: deque[str] = deque(maxlen=20)
        self._up = threading.Event()
        self._got_status = False
        try:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                         stdin=subprocess.DEVNULL, text=True)
        except OSError as e:
            super().close()
            raise ControllerError(f"{self.name}: cannot start the capture process ({e})") from None
        self._report: list[str] = []
        self._err = threading.Thread(target=self._relay, daemon=True, name="capture-stderr")
        self._err.start()
        self._out = threading.Thread(target=lambda: self._report.extend(self.proc.stdout), daemon=True)
        self._out.start()
        self._watch = threading.Thread(target=self._wait_exit, daemon=True, name="capture-exit")
        self._watch.start()
        # Up: its first status line (a frame went through). Failed to start (no such camera,
        # a video it cannot read): its one-line error becomes ours.
        if not self._up.wait(start_timeout) and self.proc.poll() is None:
            self.close()
            raise ControllerError(f"{self.name}: the capture process gave no frame within "
                                  f"{start_timeout:.0f} s")
        if self.proc.poll() not in (None, 0) and not self._got_status:
            self.close()
            raise ControllerError(self._error_line() or f"{self.name}: the capture process failed")

    def _relay(self) -> None:
        for line in self.proc.stderr:
            line = line.rstrip()
            self._said.append(line)
            if line.startswith("capture:"):
                self._got_status = True
                self._up.set()
                print(f"{self.name}: {line}", file=sys.stderr, flush=True)

    def _error_line(self) -> str:
        prefix = "reactor capture: error: "
        last = next((s for s in reversed(self._said) if s.startswith(prefix)), "")
        return last[len(prefix):]

    def _wait_exit(self) -> None:
        rc = self.proc.wait()
        self._err.join(timeout=2.0)
        if rc != 0 and not self._closing and self._got_status:
            last = self._error_line() or (self._said[-1] if self._said else "")
            self.failure = f"the capture process exited with status {rc}: {last}"
            print(f"{self.name}: {self.failure}", file=sys.stderr, flush=True)
        self._up.set()
        self._stop.wait(0.2)  # its last datagrams are read first
        with self._cond:
            self.ended = True  # a camera's process only ends on failure; a video's at its end
            self._cond.notify_all()

    failure: str | None = None
    _closing = False

    def stats(self) -> dict:
        out = super().stats()
        if self.ended and self.proc.poll() is None:  # the video is done: its report follows
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                pass
        if self.proc.poll() is not None:
            self._out.join(timeout=2.0)
        out["capture_exit"] = self.proc.poll()
        if self.failure:
            out["capture_failure"] = self.failure
        try:
            out["capture"] = json.loads("".join(self._report)) if self._report else None
        except json.JSONDecodeError:
            out["capture"] = None
        return out

    def close(self) -> None:
        if self.ended and self.proc.poll() is None:  # a video's end: let it finish its report
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                pass
        if self.proc.poll() is None:
            self._closing = True
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._out.join(timeout=2.0)
        super().close()
