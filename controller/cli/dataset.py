"""`reactor dataset synth|info|sheet|stats|from-mocap|to-mocap`: make, inspect and prepare
interaction data; convert mocap files (BVH, AMASS) to and from the ReGenNet layout."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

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

    fm = ds.add_parser(
        "from-mocap", help="add a two-person mocap capture to a ReGenNet-layout file",
        description="Read the actor's and the reactor's files of one capture (BVH: any of the "
                    "smplx, mixamo/noitom, cmu, xsens namings, rest poses, units and axes; or AMASS "
                    ".npz, z-up) onto SMPL-X at 30 fps and add them as clip KEY [T, 56, 6] to OUT "
                    "(made if missing). Both keep the capture's world; --ground lifts both by the "
                    "amount that puts the actor's first-frame feet on the floor.")
    fm.add_argument("--actor", required=True, help="the actor's file (.bvh or AMASS .npz)")
    fm.add_argument("--reactor", required=True, help="the reactor's file (.bvh or AMASS .npz)")
    fm.add_argument("--key", required=True,
                    help="clip key with its label, NTU style (S001C001P001R001A058) or Chi3D (s02_Hug_1)")
    fm.add_argument("--out", required=True, help="HDF5 file in the ReGenNet layout, e.g. xsub.train.h5")
    fm.add_argument("--replace", action="store_true", help="overwrite a clip of the same key")
    _mocap_options(fm)
    fm.set_defaults(func=_from_mocap)

    tm = ds.add_parser(
        "to-mocap", help="write one person of a clip as BVH or AMASS .npz",
        description="Write the actor (or reactor) of clip KEY of FILE on the project's skeleton "
                    "as BVH (.bvh: the chosen joint naming, unit, up axis, rest pose, rotation "
                    "order and frame rate) or as an AMASS SMPL-X .npz (z-up).")
    tm.add_argument("file", help="HDF5 file in the ReGenNet layout")
    tm.add_argument("--key", help="clip key (default: the first)")
    tm.add_argument("--person", choices=("actor", "reactor"), default="actor", help="(default: actor)")
    tm.add_argument("--out", required=True, help="output .bvh or .npz")
    tm.add_argument("--names", default="smplx", help="BVH joint naming: smplx, mixamo, cmu, xsens "
                                                     "(default: smplx)")
    tm.add_argument("--unit", default="m", help="BVH length unit: m, cm, mm, inch, ... (default: m)")
    tm.add_argument("--up", default="y", help="BVH up axis, e.g. y or z (default: y)")
    tm.add_argument("--arms-down", type=float, default=0.0,
                    help="BVH rest pose: arms lowered by this many degrees (0 = T-pose, 45 = A-pose)")
    tm.add_argument("--order", default="ZXY", help="BVH rotation channel order (default: ZXY)")
    tm.add_argument("--fps", type=float, default=30.0, help="frame rate of the file (default: 30)")
    tm.set_defaults(func=_to_mocap)

    st = ds.add_parser("stats", help="compute normalisation statistics of a training file",
                       description="Write feature_stats.npz beside TRAIN.h5 (needed to train on real files).")
    st.add_argument("train", help="training file, e.g. xsub.train.h5")
    st.set_defaults(func=_stats)


def _mocap_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--names", help="BVH joint naming: smplx, mixamo (also noitom), cmu, xsens, or a "
                                   "JSON file {\"SMPL-X joint\": \"file joint\"} (default: the "
                                   "map that matches most joints)")
    p.add_argument("--unit", help="BVH length unit: m, cm, mm, inch, ft or a number of metres "
                                  "(default: the one that gives a human height)")
    p.add_argument("--up", help="BVH up axis, e.g. y or z (default: from the rest pose)")
    p.add_argument("--forward", help="the way the BVH subject faces at rest, e.g. z or -y "
                                     "(default: from the rest pose)")
    p.add_argument("--no-ground", dest="ground", action="store_false",
                   help="keep the file's heights (default: feet of the first frame on the floor)")


def _from_mocap(args: argparse.Namespace) -> int:
    from marrs.data.regennet import add_clip
    from marrs.mocap.files import mocap_pair
    from marrs.mocap.retarget import load_names

    opts = {"names": load_names(args.names), "unit": args.unit and _unit(args.unit), "up": args.up,
            "forward": args.forward, "ground": args.ground}
    opts = {k: v for k, v in opts.items() if v is not None}
    clip, info = mocap_pair(args.actor, args.reactor, **opts)
    add_clip(args.out, args.key, clip, replace=args.replace)
    print(json.dumps({"out": args.out, "key": args.key, **info}, indent=1))
    return 0


def _unit(value: str):
    try:
        return float(value)
    except ValueError:
        return value


def _to_mocap(args: argparse.Namespace) -> int:
    from marrs.data.regennet import list_keys, read_clip
    from marrs.errors import MocapError

    key = args.key or list_keys(args.file)[0]
    clip = read_clip(args.file, key)
    pose = clip.actor if args.person == "actor" else clip.reactor
    suffix = Path(args.out).suffix.lower()
    if suffix == ".bvh":
        from marrs.mocap.retarget import write_bvh

        write_bvh(args.out, pose, names=args.names, unit=_unit(args.unit), up=args.up,
                  arms_down_deg=args.arms_down, order=args.order, file_fps=args.fps)
    elif suffix == ".npz":
        from marrs.mocap.amass import write_amass

        write_amass(args.out, pose, file_fps=args.fps)
    else:
        raise MocapError(f"{args.out}: write .bvh or .npz (AMASS SMPL-X)")
    print(f"wrote {args.out}: the {args.person} of {key}, {len(pose)} frames at 30 fps"
          + (f" as {args.fps:g} fps" if args.fps != 30 else ""))
    return 0


def _synth(args: argparse.Namespace) -> int:
    from marrs.synth.dataset import synthesize

    for name in ("train", "test", "subjects"):
        if getattr(args, name) < (2 if name == "subjects" else 1):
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
