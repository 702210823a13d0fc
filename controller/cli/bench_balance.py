"""`reactor bench balance`: balanced retargeting in free-root physics, per robot and legs mode.

For each robot, the reactors of a ReGenNet file (`--per-class` clips of each class, each on
its subject's skeleton) are streamed through the retargeter as the controller does
(`Retargeter.step`, causal filter) with `--legs` follow and stand, and played in free-root
physics: falls (when and why), stumbles (a foot on the floor tipped past 20 deg onto its
edge, the robot staying up: when and why) and the most a foot tilted, stance slide per clip
(median, p95, max), the CoM's margin in the support polygon (min, 5th percentile), feet
lifted, QPs that met the CoM limit only loosened (`dynamic_fallbacks`) or not at all
(`com_fallbacks`); against today's unbalanced IK (`pinned_ik`, what the pinned simulation
gets) on the same clips: keypoint error of hands and head and CPU time per frame (thread
time of `step`; pinned to one core unless `--all-cores`). JSON with "hardware" (CPU, the
one thread, load before and after).

`--reactors streamed`: instead of the file's reactors, the model's (`--model`, default the
shipped weights) streamed reactions to the same clips' actors, one actor frame at a time as
the controller feeds it (`StreamingReactor`, sampling seed `--seed` + the clip's index),
each on the reactor's skeleton: what a robot in front of those actors would be sent.
"""

from __future__ import annotations

import argparse
import os

from controller.cli.report import print_json
from controller.cli.robot_option import ROBOT_HELP


def register(bench_subparsers) -> None:
    p = bench_subparsers.add_parser(
        "balance", help="balanced retargeting in free-root physics: falls, foot slide, CoM margin",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True,
                   help="ReGenNet HDF5 file whose reactors to use (e.g. the synthetic xsub.test.h5)")
    p.add_argument("--robot", "--robots", dest="robots", nargs="+",
                   default=["op3", "g1", "h1", "t1", "humanoid"], help=f"one or more: {ROBOT_HELP}")
    p.add_argument("--per-class", type=int, default=20,
                   help="the first N clips of each class (0: every clip)")
    p.add_argument("--clips", type=int, default=0, help="use only the first N clips (0: all)")
    p.add_argument("--legs", nargs="+", choices=("follow", "stand"), default=["follow", "stand"])
    p.add_argument("--reactors", choices=("real", "streamed"), default="real",
                   help="real: the file's reactors (default); streamed: the model's streamed "
                        "reactions to the file's actors")
    p.add_argument("--model", default=None, metavar="PATH[,KEY=VALUE...]",
                   help="with --reactors streamed: causal MARRS checkpoint folder (default: the "
                        "shipped marrs/weights/nano); KEY=VALUE overrides a sampling option")
    p.add_argument("--seed", type=int, default=0,
                   help="with --reactors streamed: sampling seed (clip k uses seed + k)")
    p.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    p.add_argument("--out", help="also write the JSON here")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from marrs.hardware import pin_to_one_core
    from retarget.bench import machine, pick_clips
    from retarget.robots import load_robot
    from sim.balance_bench import balance_figures

    if not args.all_cores:
        pin_to_one_core()
    clips = pick_clips(args.data, args.per_class, args.clips)
    report = {"data": args.data, "per_class": args.per_class, "one_core": not args.all_cores,
              "reactors": args.reactors, "hardware": machine(), "robots": {}}
    if args.reactors == "streamed":
        clips, report["model"] = streamed(args.data, clips, args.model, args.seed)
    for name in args.robots:
        robot = load_robot(name)
        with tqdm(total=len(clips), desc=f"balance {name}", unit="clip") as bar:
            report["robots"][name] = balance_figures(robot, clips, tuple(args.legs), bar.update)
    report["hardware"]["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print_json(report, args.out)
    return 0


def streamed(data: str, clips: list[tuple], spec: str | None, seed: int) -> tuple[list[tuple], str]:
    """The clips with their reactors replaced by the model's streamed reactions to their
    actors; and which model (a checkpoint that cannot stream is refused by name)."""
    from tqdm import tqdm

    from controller.errors import ControllerError
    from controller.model_stage import load_model
    from marrs.data.regennet import iter_clips
    from marrs.model.streaming import StreamingReactor, stream_clip

    model, info = load_model(spec)
    if not info.trained:
        raise ControllerError(f"--reactors streamed: no trained model at {info.path}; give --model PATH")
    if not model.cfg.generator.causal:
        raise ControllerError(f"--model {info.path}: an offline model cannot stream; give a causal one")
    actors = {c.key: c.actor for c in iter_clips(data, [k for k, _, _ in clips])}
    out = []
    for k, (key, _, skel) in enumerate(tqdm(clips, desc="streaming the model", unit="clip")):
        out.append((key, stream_clip(StreamingReactor(model, seed=seed + k), actors[key]), skel))
    return out, info.path
