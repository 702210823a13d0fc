"""`reactor bench capture` (in the capture environment): the camera path's speed.

- landmarks + fit: frames per second of each landmark graph (--graphs: MediaPipe Pose with
  Hands where the pose sees a hand, and Holistic; video mode, model_complexity 1), with the
  ratio to Holistic, and the SMPL-X fit on 640 x 480 frames of a photograph bundled with scikit-image
  (astronaut.png at 480 x 480, black bars either side), the process pinned to one CPU core;
- fit alone: milliseconds per frame of the fit on the landmarks those frames gave, and on
  landmarks with both hands in view (made from the demo clip by forward kinematics: the
  photograph shows no hand);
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

from controller.capture.bench import fit_with_hands, reference_matmul3_us
from controller.capture.env import GRAPHS


def register(bench_subparsers) -> None:
    p = bench_subparsers.add_parser("capture", help="camera path: landmarks + fit fps, fit alone, latency",
                                    description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=90, help="frames per run (default: 90)")
    p.add_argument("--repeats", type=int, default=3, help="runs (default: 3)")
    p.add_argument("--core", type=int, help="CPU core to pin to (default: the last usable one)")
    p.add_argument("--graphs", nargs="+", default=list(GRAPHS), choices=GRAPHS,
                   help="MediaPipe graphs to measure, each run in turn (default: pose+hands holistic)")
    p.add_argument("--fit-passes", type=int, default=4,
                   help="passes over the demo clip's actor and reactor (117 frames each) per run of the "
                        "fit alone with both hands (default: 4)")
    p.add_argument("--fit-only", action="store_true",
                   help="only the fit alone with both hands (no MediaPipe graphs): a quick figure")
    p.set_defaults(func=run)


class _Recording:
    """A landmarker that keeps what it returned (for the fit-alone figure)."""

    def __init__(self, landmarker, into: list):
        self.landmarker, self.into = landmarker, into

    def __call__(self, frame):
        lm = self.landmarker(frame)
        self.into.append(lm)
        return lm


def run(args) -> int:
    import numpy as np

    from controller.capture.env import require_mediapipe
    from marrs.hardware import describe

    core = args.core if args.core is not None else sorted(os.sched_getaffinity(0))[-1]
    os.sched_setaffinity(0, {core})  # before the graph starts its threads: they inherit it
    if args.fit_only:  # numpy only: runs in either environment (numpy's version is in the figures)
        out = {"bench": "capture", "hardware": describe(threads="1 core", core=core, numpy=np.__version__,
                                                         reference_matmul3_us=round(reference_matmul3_us(), 3)),
               "fit_alone_with_hands": fit_with_hands(args.repeats, args.fit_passes)}
        print(json.dumps(out, indent=1))
        return 0
    require_mediapipe()
    import cv2
    import skimage

    img = cv2.imread(os.path.join(os.path.dirname(skimage.__file__), "data", "astronaut.png"))
    img = cv2.copyMakeBorder(cv2.resize(img, (480, 480)), 0, 0, 80, 80, cv2.BORDER_CONSTANT, value=0)
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    runs: dict[str, list[dict]] = {g: [] for g in args.graphs}
    bodies: dict[str, list] = {}
    for _ in range(args.repeats):
        for graph in args.graphs:
            rep, recorded = _run_once(graph, rgb, args.frames, rx.getsockname())
            runs[graph].append(rep)
            bodies.setdefault(graph, [lm.body for lm in recorded])
    rx.close()

    def med(rs, key):
        vals = [r[key] for r in rs if isinstance(r[key], (int, float))]
        return round(float(np.median(vals)), 3) if vals else None

    out = {"bench": "capture", "frame": "640x480", "model_complexity": 1,
           "hardware": describe(threads="1 core", core=core, numpy=np.__version__,
                                reference_matmul3_us=round(reference_matmul3_us(), 3)),
           "graphs": {}}
    for graph, rs in runs.items():
        out["graphs"][graph] = {"median": {k: med(rs, k) for k in rs[0] if k != "hand_graph_alone"}, "runs": rs}
        alone = [r["hand_graph_alone"]["cpu_ms_per_frame"] for r in rs if r["hand_graph_alone"]]
        if alone:
            out["graphs"][graph]["hand_graph_alone_cpu_ms_p50"] = round(float(np.median(alone)), 2)
        if graph != "holistic" and "holistic" in bodies:  # the same pose model: how far apart
            d = [np.linalg.norm(a - b, axis=-1).mean() for a, b in zip(bodies[graph], bodies["holistic"], strict=False)
                 if a is not None and b is not None]
            out["graphs"][graph]["body_landmarks_vs_holistic_cm"] = round(100 * float(np.mean(d)), 3) if d else None
    out["fit_alone_with_hands"] = fit_with_hands(args.repeats, args.fit_passes)
    if "holistic" in runs:
        ref = out["graphs"]["holistic"]["median"]["fps_on_a_free_core"]
        for graph in runs:
            fps = out["graphs"][graph]["median"]["fps_on_a_free_core"]
            out["graphs"][graph]["fps_vs_holistic"] = round(fps / ref, 3) if fps and ref else None
    print(json.dumps(out, indent=1))
    return 0


def _run_once(graph: str, rgb, n: int, to) -> tuple[dict, list]:
    """One run of `n` frames through `graph`: its figures, and the landmarks it gave."""
    import numpy as np

    from controller.capture.holistic import Landmarker
    from controller.capture.pipeline import Capture, run_capture
    from marrs.mocap.fit import FitConfig, LandmarkFit

    landmarker = Landmarker(static=False, graph=graph)
    recorded: list = []

    def frames():
        for i in range(n):
            frame = np.roll(rgb, abs(i % 8 - 4), axis=1)
            yield time.perf_counter(), frame

    cap = Capture(_Recording(landmarker, recorded), LandmarkFit(FitConfig()), status=lambda _msg: None)
    t0, c0 = time.perf_counter(), time.process_time()
    rep = run_capture(cap, frames(), to=to)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    hands_run = landmarker.hands_run
    hand_graph = None
    if graph != "holistic":  # what a frame with a hand in view adds: the hand graph on every frame
        c0, found = time.process_time(), 0
        for i in range(20):
            found += landmarker.hand_graph(np.roll(rgb, abs(i % 8 - 4), axis=1))
        hand_graph = {"cpu_ms_per_frame": round((time.process_time() - c0) / 20 * 1e3, 2), "hands_found": found}
    landmarker.close()
    fit = LandmarkFit(FitConfig())
    fit_ms, fit_cpu_ms = [], []
    for i, lm in enumerate(recorded):
        a, ac = time.perf_counter(), time.thread_time()
        fit.fit(i / 30, lm.body, lm.visibility, lm.hands, lm.aspect)
        if lm.body is not None:
            fit_ms.append((time.perf_counter() - a) * 1e3)
            fit_cpu_ms.append((time.thread_time() - ac) * 1e3)
    return {"fps": round(n / wall, 2),
            "cpu_ms_per_frame": round(cpu / n * 1e3, 2),
            "fps_on_a_free_core": round(n / cpu, 2),
            "frames_with_person": rep["frames_with_person"],
            "frames_with_hands": sum(any(h is not None for h in lm.hands) for lm in recorded),
            "hand_graph_runs": hands_run,
            "landmarks_ms_p50": rep["landmarks_ms_p50"], "landmarks_ms_p99": rep["landmarks_ms_p99"],
            "fit_alone_ms_p50": round(float(np.median(fit_ms)), 3) if fit_ms else None,
            "fit_alone_ms_p99": round(float(np.percentile(fit_ms, 99)), 3) if fit_ms else None,
            "fit_alone_cpu_ms_p50": round(float(np.median(fit_cpu_ms)), 3) if fit_cpu_ms else None,
            "capture_to_packet_ms_p50": rep["capture_to_packet_ms_p50"],
            "capture_to_packet_ms_p99": rep["capture_to_packet_ms_p99"],
            "hand_graph_alone": hand_graph}, recorded
