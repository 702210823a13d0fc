"""`reactor dataset synth|info|sheet|stats|from-mocap|to-mocap`: make, inspect and prepare
interaction data; the conversions of mocap files (BVH, AMASS) to and from the ReGenNet
layout are in cli/dataset_mocap.py."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from controller.cli import dataset_mocap

DEFAULT_DIR = "build/synth"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="make, inspect and prepare interaction datasets",
                       description="Synthetic and real (ReGenNet-layout) interaction datasets; "
                                   "conversions from and to mocap files (BVH, AMASS).")
    ds = p.add_subparsers(dest="dataset_command", metavar="ACTION")
    ds.required = True

    s = ds.add_parser("synth", help="write the bundled synthetic interaction dataset",
                      description="Generate procedural two-person interactions (12 NTU-coded classes, "
                                  "several reaction modes each) in the ReGenNet HDF5 layout: "
                                  "OUT/xsub.train.h5, OUT/xsub.test.h5, OUT/manifest.json, "
                                  "OUT/feature_stats.npz. Deterministic for a seed.")
    s.add_argument("--out", default=DEFAULT_DIR, help=f"output directory (default: {DEFAULT_DIR})")
    s.add_argument("--train", type=int, default=6000, help="training clips (default: 6000)")
    s.add_argument("--test", type=int, default=2000, help="test clips (default: 2000)")
    s.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    s.add_argument("--subjects", type=int, default=40,
                   help="performers, split half train / half test (default: 40)")
    s.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    s.add_argument("--sessions", type=int, default=0, metavar="N",
                   help="also write N sessions per split: 1-5 min actor/reactor streams of idling, "
                        "approaches and retreats, all 12 interactions in random order and aborted "
                        "starts, to OUT/sessions.train.h5 and OUT/sessions.test.h5 (segment "
                        "annotations as dataset attributes and in OUT/sessions.json; default: 0)")
    s.add_argument("--session-splits", default="train,test",
                   help="the splits to write sessions for (default: train,test)")
    s.add_argument("--no-clips", action="store_true",
                   help="write only the sessions (beside clips already in OUT)")
    s.set_defaults(func=_synth)

    i = ds.add_parser("info", help="clips per class and split, lengths and sanity figures",
                      description="Summarise a dataset directory (ours) or a ReGenNet HDF5 file "
                                  "(e.g. xsub.train.h5; its test file is found by the pairing rule).")
    i.add_argument("path", help="dataset directory or .h5 file")
    i.add_argument("--json", action="store_true", help="print JSON instead of a table")
    i.set_defaults(func=_info)

    sh = ds.add_parser("sheet", help="a contact sheet: one frame of one clip per class",
                       description="Render the interaction moment (55%% of the clip) of the first clip "
                                   "of every class in FILE to one PNG, actor blue, reactor red.")
    sh.add_argument("file", help="HDF5 file in the ReGenNet layout")
    sh.add_argument("--out", default="sheet.png", help="output PNG (default: sheet.png)")
    sh.add_argument("--at", type=float, default=0.55, help="moment in each clip, 0..1 (default: 0.55)")
    sh.add_argument("--cell", default="400x300", help="size of one frame WxH (default: 400x300)")
    sh.set_defaults(func=_sheet)

    dataset_mocap.register(ds)

    st = ds.add_parser("stats", help="compute normalisation statistics of a training file",
                       description="Write feature_stats.npz beside TRAIN.h5 (needed to train on real files).")
    st.add_argument("train", help="training file, e.g. xsub.train.h5")
    st.set_defaults(func=_stats)


def _synth(args: argparse.Namespace) -> int:
    from marrs.synth.dataset import synthesize

    for name, value, least in (("train", args.train, 1), ("test", args.test, 1), ("subjects", args.subjects, 2)):
        if value < least:
            raise SystemExit(f"reactor dataset synth: --{name} must be positive")
    if args.sessions < 0 or (args.no_clips and args.sessions < 1):
        raise SystemExit("reactor dataset synth: --sessions must be positive (and given with --no-clips)")
    if not args.no_clips:
        t0 = time.perf_counter()
        m = synthesize(args.out, train=args.train, test=args.test, seed=args.seed,
                       subjects=args.subjects, workers=args.workers)
        print(f"wrote {args.train} train + {args.test} test clips of {len(m['classes'])} classes "
              f"to {args.out} in {time.perf_counter() - t0:.1f} s")
    if args.sessions:
        from marrs.synth.sessions import synthesize_sessions

        t0 = time.perf_counter()
        splits = tuple(x.strip() for x in args.session_splits.split(",") if x.strip())
        if not splits or not set(splits) <= {"train", "test"}:
            raise SystemExit(f"reactor dataset synth: --session-splits {args.session_splits!r}: "
                             f"give train, test or both")
        m = synthesize_sessions(args.out, args.sessions, seed=args.seed, subjects=args.subjects,
                                workers=args.workers, splits=splits)
        minutes = ", ".join(f"{s} {f['minutes']:.1f} min" for s, f in m["files"].items())
        print(f"wrote {args.sessions} sessions per split ({minutes}) to {args.out} "
              f"in {time.perf_counter() - t0:.1f} s")
    return 0


def _info(args: argparse.Namespace) -> int:
    from marrs.data.info import describe

    report = describe(Path(args.path))
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    for split, r in report["splits"].items():
        print(f"{split}: {r['file']}  {r['clips']} clips, {r['frames_min']}-{r['frames_max']} frames "
              f"(mean {r['frames_mean']:.0f}) at 30 fps")
        print(f"  {'label':>5}  {'class':<34} {'clips':>6}")
        for row in r["per_class"]:
            print(f"  {row['label']:>5}  {row['name']:<34} {row['clips']:>6}")
        s = r["sanity"]
        print(f"  sanity: non-finite values {s['nonfinite']}, max root speed {s['max_root_speed']:.2f} m/s, "
              f"max joint rotation {s['max_rotation']:.2f} rad, actor-reactor distance "
              f"{s['distance_min']:.2f}-{s['distance_max']:.2f} m")
    if report.get("manifest"):
        m = report["manifest"]
        print(f"synthetic: seed {m['seed']}, {m['subjects']} subjects "
              f"({m['train_subjects']} train / {m['test_subjects']} test), modes: "
              + "; ".join(f"{c['name']}: {'/'.join(c['modes'])}" for c in m["classes"]))
    return 0


def _sheet(args: argparse.Namespace) -> int:
    from PIL import Image

    from controller.cli.view import frame_size
    from sim.clip_video import contact_sheet

    Image.fromarray(contact_sheet(Path(args.file), args.at, *frame_size(args.cell, "--cell"))).save(args.out)
    print(f"wrote {args.out}")
    return 0


def _stats(args: argparse.Namespace) -> int:
    from marrs.data.stats import STATS_NAME, compute_stats

    out = Path(args.train).with_name(STATS_NAME)
    compute_stats(args.train).save(out)
    print(f"wrote {out}")
    return 0
