"""`reactor bench capture` (in the capture environment): the camera path's speed.

- landmarks + fit: frames per second of MediaPipe Holistic (video mode, model_complexity 1)
  and the SMPL-X fit on 640 x 480 frames of a photograph bundled with scikit-image
  (astronaut.png at 480 x 480, black bars either side), the process pinned to one CPU core;
- fit alone: milliseconds per frame of the fit on the landmarks those frames gave;
- capture -> packet: from a frame's capture to its UDP packet leaving (landmarks, fit,
  resampling, encoding, send) to a local socket.
Wall-clock figures, and the process's CPU time per frame (`fps_on_a_free_core` = frames
per CPU second: what one core gives when nothing else wants it; MediaPipe's threads all
run on the pinned core, so this counts them). Several runs; each run's figures and their
medians (p50 and p99 per frame). The machine
and its load come with them (marrs.hardware.describe), and a reference figure measured
in the same run (a 3 x 3 matrix product in numpy) to scale by on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import time


def register(bench_subparsers) -> None:
    p = bench_subparsers.add_parser("capture", help="camera path: landmarks + fit fps, fit alone, latency",
                                    description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=90, help="frames per run (default: 90)")
    p.add_argument("--repeats", type=int, default=3, help="runs (default: 3)")
    p.add_argument("--core", type=int, help="CPU core to pin to (default: the last usable one)")
    p.set_defaults(func=run)


class _Recording:
    """A landmarker that keeps what it returned (for the fit-alone figure)."""

    def __init__(self, landmarker, into: list):
        self.landmarker, self.into = landmarker, into

    def __call__(self, frame):
        lm = self.landmarker(frame)
        self.into.append(lm)
        return lm


def _reference_us() -> float:
    import numpy as np

    a = np.eye(3)
    t = time.perf_counter()
    for _ in range(20000):
        a @ a
    return (time.perf_counter() - t) / 20000 * 1e6


def run(args) -> int:
    import numpy as np

    from controller.capture.env import require_mediapipe
    from controller.capture.holistic import Landmarker
    from controller.capture.pipeline import Capture, run_capture
    from marrs.hardware import describe
    from marrs.mocap.fit import FitConfig, LandmarkFit

    require_mediapipe()
    import cv2
    import skimage

    core = args.core if args.core is not None else sorted(os.sched_getaffinity(0))[-1]
    os.sched_setaffinity(0, {core})  # before the graph starts its threads: they inherit it
    img = cv2.imread(os.path.join(os.path.dirname(skimage.__file__), "data", "astronaut.png"))
    img = cv2.copyMakeBorder(cv2.resize(img, (480, 480)), 0, 0, 80, 80, cv2.BORDER_CONSTANT, value=0)
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    runs = []
    for _ in range(args.repeats):
        landmarker = Landmarker(static=False)
        recorded = []

        def frames():
            for i in range(args.frames):
                frame = np.roll(rgb, abs(i % 8 - 4), axis=1)
                yield time.perf_counter(), frame

        cap = Capture(_Recording(landmarker, recorded), LandmarkFit(FitConfig()), status=lambda _msg: None)
        t0, c0 = time.perf_counter(), time.process_time()
        rep = run_capture(cap, frames(), to=rx.getsockname())
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        landmarker.close()
        fit = LandmarkFit(FitConfig())
        fit_ms, fit_cpu_ms = [], []
        for i, lm in enumerate(recorded):
            a, ac = time.perf_counter(), time.thread_time()
            fit.fit(i / 30, lm.body, lm.visibility, lm.hands, lm.aspect)
            if lm.body is not None:
                fit_ms.append((time.perf_counter() - a) * 1e3)
                fit_cpu_ms.append((time.thread_time() - ac) * 1e3)
        runs.append({"fps": round(args.frames / wall, 2),
                     "cpu_ms_per_frame": round(cpu / args.frames * 1e3, 2),
                     "fps_on_a_free_core": round(args.frames / cpu, 2),
                     "frames_with_person": rep["frames_with_person"],
                     "landmarks_ms_p50": rep["landmarks_ms_p50"], "landmarks_ms_p99": rep["landmarks_ms_p99"],
                     "fit_alone_ms_p50": round(float(np.median(fit_ms)), 3) if fit_ms else None,
                     "fit_alone_ms_p99": round(float(np.percentile(fit_ms, 99)), 3) if fit_ms else None,
                     "fit_alone_cpu_ms_p50": round(float(np.median(fit_cpu_ms)), 3) if fit_cpu_ms else None,
                     "capture_to_packet_ms_p50": rep["capture_to_packet_ms_p50"],
                     "capture_to_packet_ms_p99": rep["capture_to_packet_ms_p99"]})
    rx.close()

    def med(key):
        vals = [r[key] for r in runs if r[key] is not None]
        return round(float(np.median(vals)), 3) if vals else None

    out = {"bench": "capture", "frame": "640x480", "model_complexity": 1,
           "hardware": describe(threads="1 core", core=core, reference_matmul3_us=round(_reference_us(), 3)),
           "median": {k: med(k) for k in runs[0]}, "runs": runs}
    print(json.dumps(out, indent=1))
    return 0
