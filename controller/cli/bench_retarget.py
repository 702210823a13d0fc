"""`reactor bench retarget`: retargeting speed and quality per robot, and simulation speed.

Speed: per-frame times of the whole `Retargeter.step` and of its IK solve alone (p50/p99),
pinned to one CPU core, as wall-clock and as the thread's CPU time (what the frame costs
when other processes share the core), over `--repeats` runs: each run's figures, their
medians and the quietest run. Quality, on the reactors of a ReGenNet file (the synthetic
test split, `--per-class` clips of each class, each with its subject's skeleton when the
dataset's manifest knows it) or a built-in motion: keypoint error after scaling (head,
elbows, wrists, feet; over robot height), limit violations, and jitter (RMS joint
acceleration) of each mode against the unfiltered per-frame IK: the causal filter (what
a stream gets, `Retargeter.step`) and the offline whole-clip smoother (what `reactor
retarget` uses, `Retargeter.run(clip, offline=True)`), as the jitter ratio and the
keypoint error change, on all joints and on the body alone (no fingers), on the clean
reactors and with `--noise` [rad] of Gaussian noise on the body joint rotations (errors
then also against the clean motion). Simulation: simulated seconds per wall-clock
second, pinned and free root, self-collision ticks; "hardware": CPU model, cores and the
one thread the bench runs on, load average before and after.
"""

from __future__ import annotations

import argparse
import os
from functools import partial

from controller.cli.report import print_json
from controller.cli.robot_option import ROBOT_HELP


def register(bench_subparsers) -> None:
    p = bench_subparsers.add_parser(
        "retarget", help="retargeting speed (p50/p99 per frame) and quality per robot",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", help="ReGenNet HDF5 file whose reactors to use "
                                  "(e.g. the synthetic xsub.test.h5); default: a built-in motion")
    p.add_argument("--robot", "--robots", dest="robots", nargs="+",
                   default=["op3", "g1", "h1", "t1", "humanoid"], help=f"one or more: {ROBOT_HELP}")
    p.add_argument("--clips", type=int, default=0,
                   help="use only the first N clips (0: all; a quick run: --clips 24 --per-class 2)")
    p.add_argument("--per-class", type=int, default=0,
                   help="with --data: the first N clips of each class (0: every clip, the default)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes sharing the quality and self-collision clips (the timing "
                        "runs alone on one core first; the figures do not depend on it)")
    p.add_argument("--sim-every", type=int, default=20, metavar="K",
                   help="self-collisions: every clip's commanded poses are checked (causal "
                        "and offline, no physics), and every K-th clip is also played in the "
                        "pinned simulation (1: every clip; default: 20)")
    p.add_argument("--no-self-collisions", dest="self_collisions", action="store_false",
                   help="skip the self-collision checks")
    p.add_argument("--timing-frames", type=int, default=600, help="frames timed per robot")
    p.add_argument("--repeats", type=int, default=3, help="timing runs per robot")
    p.add_argument("--sim-seconds", type=float, default=4.0)
    p.add_argument("--noise", type=float, default=0.02,
                   help="also report quality with Gaussian noise of this std [rad] on the body "
                        "joint rotations (pose-estimator-like input), errors against the clean "
                        "motion (0: clean only)")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise")
    p.add_argument("--collisions", action=argparse.BooleanOptionalAction, default=None,
                   help="self-collision avoidance in the IK (default: each robot's own)")
    p.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    p.add_argument("--out", help="also write the JSON here")
    p.set_defaults(func=run)


def run(args) -> int:
    from marrs.hardware import pin_to_one_core
    from retarget.bench import machine, pick_clips, robot_figures
    from retarget.robots import load_robot
    from sim.bench import SelfCollisions, sim_speed

    if not args.all_cores:
        pin_to_one_core()
    clips = pick_clips(args.data, args.per_class, args.clips)
    longest = max(clips, key=lambda c: len(c[1]))
    report = {"data": args.data or "builtin", "one_core": not args.all_cores,
              "hardware": machine(), "robots": {}}
    for name in args.robots:
        robot = load_robot(name)
        entry = robot_figures(robot, clips, args.timing_frames, args.repeats, args.noise, args.seed,
                              args.collisions,
                              partial(SelfCollisions, sim_every=args.sim_every)
                              if args.self_collisions else None,
                              args.workers)
        entry["sim"] = sim_speed(robot, longest[1], args.sim_seconds, longest[2], args.collisions)
        report["robots"][name] = entry
    report["hardware"]["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print_json(report, args.out)
    return 0
