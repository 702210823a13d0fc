"""`reactor demo`: the whole pipeline on embedded defaults.

The bundled actor clips (controller/data/demo_actor.h5: wave, handshake, punch and high
five from the synthetic test split) stream through the shipped online MARRS model,
retargeting (balanced: the robot's own `--legs`), the safety filter and watchdog into the
simulated robot, standing on the floor on its own feet (a free root under gravity;
--sim-mode pinned holds it up); writes demo.mp4
(actor blue, robot reacting), demo.json (latency per stage p50/p99, deadline misses,
tracking error) and demo.jsonl (the session recording), and prints a summary.

By default the replay runs in virtual time: waits between frames are skipped, the work
itself takes its real time, so latencies are those of a real-time stream as long as the
work keeps up with 30 Hz. The model runs in a worker process (--no-model-process: inside
the loop's ticks); the video is rendered after the loop, from the states it kept. --realtime paces the clip at 30 Hz on the wall clock. --bus
sends the commands through the real dynamixel-sdk and driver to the virtual XM430 chain
backed by the simulation (the OP3, in real time).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from controller.cli import loop_options
from controller.cli.robot_option import ROBOT_HELP
from controller.data import DEMO_CLIP, DEMO_KEYS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the whole pipeline on the bundled clip, write demo.mp4 and demo.json",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="demo.mp4", help="video path; the report and recording go beside "
                   "it (.json, .jsonl) (default: demo.mp4)")
    p.add_argument("--robot", default="op3", help=f"{ROBOT_HELP} (default: op3, the robot with a servo table "
                   "for --bus, which stands on its own feet through the shipped model's reactions)")
    p.add_argument("--bus", action="store_true", help="through the real SDK and the virtual servo chain "
                   "backed by the simulation (real time)")
    p.add_argument("--clip", default=str(DEMO_CLIP), help="actor clip (default: the bundled one)")
    p.add_argument("--keys", nargs="*", default=None, help="HDF5 keys to play in order (default: wave, "
                   "handshake, punch from the bundled clip; all four with --clip given)")
    p.add_argument("--model", default=None, metavar="PATH[,KEY=VALUE...]",
                   help="checkpoint folder (default: the shipped marrs/weights/nano); KEY=VALUE overrides a "
                        "sampling option of its config, e.g. marrs/weights/nano,temperature=1.0")
    p.add_argument("--realtime", action="store_true", help="pace the replay on the wall clock")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default: 0)")
    loop_options.add(p, rt_priority=0)
    p.add_argument("--width", type=int, default=480, help="video width (default: 480)")
    p.add_argument("--height", type=int, default=360, help="video height (default: 360)")
    p.add_argument("--every", type=int, default=2, help="render every n-th 30 Hz frame (default: 2, "
                   "a 15 fps video: software rendering dominates the demo's time)")
    loop_options.add_view(p)
    loop_options.add_rrd(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from controller import session_options as so
    from controller.cli.report import write_json
    from controller.session import run_session
    from marrs.data.clips import ClipSkeletons
    from marrs.data.regennet import list_keys
    from marrs.hardware import describe

    t0 = time.perf_counter()
    robot = args.robot
    keys = args.keys or (DEMO_KEYS if args.clip == str(DEMO_CLIP) else list_keys(args.clip)[:1])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    opts = so.SessionOptions(
        source=so.SourceOptions(args.clip, keys=keys, skeleton=ClipSkeletons(args.clip)(keys[0])[0]),
        robot=robot,
        model=so.ModelOptions(args.model, seed=args.seed, worker=args.model_process),
        retarget=loop_options.retarget_options(args),
        sinks=so.SinkOptions(("virtual",) if args.bus else ("sim",), sim_mode=args.sim_mode),
        outputs=so.OutputOptions(record=str(out.with_suffix(".jsonl")), rrd=args.rrd, view=args.view,
                                 view_linger=args.view_linger,
                                 video=so.VideoOptions(str(out), every=args.every, fast=True, width=args.width,
                                                    height=args.height)),
        run=so.RunOptions(virtual_time=not (args.realtime or args.bus), rt_priority=args.rt_priority))
    report, _ = run_session(opts)
    report = {"demo": "reactor demo" + (" --bus" if args.bus else ""), "clip": args.clip, "keys": keys,
              "hardware": describe(), **report, "wall_s": round(time.perf_counter() - t0, 2)}
    write_json(report, out.with_suffix(".json"))
    lat, st = report["latency_ms"] or {}, report["stages_ms"]
    sink = report["sinks"][0]
    print(f"reactor demo: {robot} via {sink['sink']}, model {report['model']['path']}"
          f"{'' if report['model']['trained'] else ' (UNTRAINED)'}; {report['frames_in']} actor frames, "
          f"{report['commands']} commands, {'virtual' if report['virtual_time'] else 'real'} time")
    print(f"  latency arrival->command p50 {lat.get('p50')} ms, p99 {lat.get('p99')} ms "
          f"(target {report['latency_target_ms']} ms); deadline misses {report['deadline_misses']}"
          f"/{report['work_ticks']} ticks; model {report['model_stage']['process']}")
    print("  stages p50/p99 [ms]: " + ", ".join(f"{k} {v['p50']}/{v['p99']}" for k, v in st.items()))
    print(f"  tracking error RMS {sink['tracking_rms_rad']:.4f} rad, max {sink['tracking_max_rad']:.3f} rad; "
          f"safety {report['safety']}; retarget failures {report['retarget_failures']}")
    if sink.get("mode") == "free":
        print("  " + free_root_summary(sink))
    rrd = f", {args.rrd}" if args.rrd else ""
    print(f"  wrote {out}, {out.with_suffix('.json')}, {out.with_suffix('.jsonl')}{rrd} in {report['wall_s']} s")
    return 0 if report["stopped_by"] == "end of stream" else 1


def free_root_summary(sink: dict) -> str:
    """One line on the simulated robot on its own feet (a free-root sim sink's report)."""
    fall = f"fell: {sink['fall_reason']} at {sink['fall_time_s']:.2f} s" if sink["fell"] else "no fall"
    stumble = (f"stumbled at {sink['stumble_time_s']:.2f} s: {sink['stumble_reason']}"
               if sink["stumble_time_s"] is not None else "no stumble")
    margin = sink["com_margin_min_m"]
    return (f"free root: {fall}, {stumble} (feet tilted at most {sink['foot_tilt_max_deg']:.1f} deg); "
            f"stance slide {100 * sink['stance_slide_m']:.2f} cm, CoM margin min "
            + ("-" if margin is None else f"{100 * margin:.1f} cm"))
