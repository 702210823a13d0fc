"""`reactor demo`: the main job on embedded defaults.

Until the real-time controller lands, the demo exercises the data path end to end: it
synthesises one clip of every interaction class, checks that each interaction really
happens, and renders them to a video.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job on the embedded defaults",
                       description="Synthesise one interaction of every class, check each, and write "
                                   "demo.mp4 (actor blue, reactor red), demo.png (one frame per "
                                   "class) and demo.json.")
    p.add_argument("--out", default="demo.mp4", help="video path (default: demo.mp4)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from marrs.data.regennet import Clip
    from marrs.synth.actions import ACTIONS
    from marrs.synth.checks import check
    from marrs.synth.generate import generate
    from marrs.synth.stage import Subject

    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    report, videos = {"classes": {}}, []
    work = Path("build/demo")
    work.mkdir(parents=True, exist_ok=True)
    from controller.cli.view import render_clip_with

    for k, action in enumerate(ACTIONS):
        a, r = Subject.sample(2 * k + 1, rng), Subject.sample(2 * k + 2, rng)
        s = generate(action, a, r, rng)
        result = check(action.name, s.actor, s.reactor, a.skeleton(), r.skeleton())
        report["classes"][action.name] = {"mode": s.mode, "frames": int(s.actor.shape[0]),
                                          "check_passed": bool(result.passed),
                                          "figure": round(result.figure, 4), "what": result.what}
        print(f"{action.name:>16}: {s.mode:<16} {'ok ' if result.passed else 'FAIL'} "
              f"{result.figure:7.3f}  {result.what}")
        videos.append((Clip(f"A{action.code:03d}", s.actor, s.reactor), a.skeleton(), r.skeleton()))
    render_clip_with(videos, Path(args.out), width=480, height=360,
                     sheet=Path(args.out).with_suffix(".png"))
    report["wall_s"] = round(time.perf_counter() - t0, 2)
    Path(args.out).with_suffix(".json").write_text(json.dumps(report, indent=1))
    passed = sum(v["check_passed"] for v in report["classes"].values())
    print(f"wrote {args.out}, its contact sheet {Path(args.out).with_suffix('.png')} and "
          f"{Path(args.out).with_suffix('.json')}: {passed}/{len(ACTIONS)} "
          f"interactions pass their checks, {report['wall_s']} s")
    return 0 if passed == len(ACTIONS) else 1
