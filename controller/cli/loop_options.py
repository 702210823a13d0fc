"""Options the commands that run the loop share (run, demo, bench loop; ROS 2: run, bench loop)."""

from __future__ import annotations

import argparse

from controller.realtime import MAX_PRIORITY


def _priority(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 0 <= v <= MAX_PRIORITY:
        raise argparse.ArgumentTypeError(f"{text!r} is not a priority 0..{MAX_PRIORITY} (0 = off)")
    return v


def sink_names(text: str) -> tuple[str, ...]:
    """--sink sim,ros2 -> ("sim", "ros2") (checked by controller.session_options.SinkOptions)."""
    return tuple(s.strip() for s in text.split(",") if s.strip())


def add(p: argparse.ArgumentParser, rt_priority: int) -> None:
    p.add_argument("--sim-mode", choices=("free", "pinned"), default=None,
                   help="the simulated robot: free = free root under gravity, standing on its own "
                        "feet (a fall stops the session: exit status 5); pinned = root held on the "
                        "retargeted root (default: free for a robot whose body map names feet)")
    p.add_argument("--legs", choices=("follow", "stand", "none"), default="robot",
                   help="balanced retargeting, the same for every sink (simulation and servo "
                        "bus): follow = whole body, feet planted, a foot lifts only with the "
                        "person's and with the CoM over the other; stand = fixed stance, only "
                        "the upper body follows; none = the unbalanced IK (default: the robot's "
                        "own, `legs` in its body map; none for a robot without feet)")
    p.add_argument("--model-process", action=argparse.BooleanOptionalAction, default=True,
                   help="run the model in a worker process, off the loop's interpreter lock "
                        "(default); --no-model-process runs it inside the loop's ticks")
    p.add_argument("--rt-priority", type=_priority, default=rt_priority, metavar="N",
                   help=f"SCHED_FIFO priority 1-99 of the loop's threads (the model worker gets "
                        f"N - 1), so other busy processes cannot delay a tick; needs root or "
                        f"CAP_SYS_NICE, else the loop runs at normal priority and says so; "
                        f"0 = off (default: {rt_priority})")


def _domain(text: str) -> int:
    from controller.ros2 import MAX_DOMAIN

    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 0 <= v <= MAX_DOMAIN:
        raise argparse.ArgumentTypeError(f"{text!r} is not a ROS 2 domain id 0..{MAX_DOMAIN} "
                                         "(ROS 2 advises 0..101)")
    return v


def _depth(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a history depth (a whole number >= 1)")
    return v


def _topic(text: str) -> tuple[str, str]:
    from controller.errors import ControllerError
    from controller.ros2 import TOPICS, dds_topic

    kind, eq, name = text.partition("=")
    if not eq or kind not in TOPICS:
        raise argparse.ArgumentTypeError(f"{text!r}: use KIND=/NAME with KIND one of {', '.join(TOPICS)}")
    try:
        dds_topic(name)
    except ControllerError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return kind, name


def add_ros2(p: argparse.ArgumentParser) -> None:
    """ROS 2 (--sink ros2, --source ros2:/TOPIC): domain, QoS and topic names."""
    from controller.ros2 import DURABILITY, RELIABILITY, TOPICS

    g = p.add_argument_group("ROS 2 (Cyclone DDS, no rclpy)")
    g.add_argument("--ros2-domain", type=_domain, default=0, metavar="ID",
                   help="ROS_DOMAIN_ID to join, 0..232 (default: 0)")
    g.add_argument("--ros2-reliability", choices=RELIABILITY, default="reliable",
                   help="QoS reliability of the topics (default: reliable)")
    g.add_argument("--ros2-durability", choices=DURABILITY, default="volatile",
                   help="QoS durability (default: volatile)")
    g.add_argument("--ros2-depth", type=_depth, default=10, metavar="N",
                   help="QoS history: keep the last N samples (default: 10)")
    g.add_argument("--ros2-topic", type=_topic, action="append", default=[], metavar="KIND=/NAME",
                   help="rename a topic --sink ros2 publishes (repeatable); defaults: "
                        + ", ".join(f"{k}={v}" for k, v in TOPICS.items()))
    g.add_argument("--ros2-frame", default="world", metavar="FRAME",
                   help="world frame of the persons' TF and the joint states (default: world)")


def ros2_options(args):
    from controller.ros2 import Ros2Options

    return Ros2Options(domain=args.ros2_domain, reliability=args.ros2_reliability,
                       depth=args.ros2_depth, durability=args.ros2_durability,
                       topics=dict(args.ros2_topic), frame_id=args.ros2_frame)


def _view_address(text: str) -> str:
    from controller.errors import ControllerError
    from controller.sinks.view import parse_address

    try:
        parse_address(text)
    except ControllerError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def add_view(p: argparse.ArgumentParser, linger: bool = True) -> None:
    """--view [HOST:]PORT (and --view-linger): the live web view."""
    p.add_argument("--view", type=_view_address, metavar="[HOST:]PORT",
                   help="serve a live web view on this port (127.0.0.1 unless a HOST is named; "
                        "0.0.0.0 for every interface): the robot's MuJoCo scene, the actor's and "
                        "the reactor's skeletons, latency, stage times, safety clamps and the state; "
                        "it never holds up the loop (a slow browser drops view updates)")
    if linger:
        p.add_argument("--view-linger", type=float, default=0.0, metavar="S",
                       help="keep the view serving the session's final state S seconds after it "
                            "ends (default: 0)")


def add_rrd(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rrd", metavar="OUT.rrd",
                   help="also write a rerun recording of the session (open with: rerun OUT.rrd), "
                        "made from the session recording after the loop")


def retarget_options(args):
    """--legs -> the session's RetargetOptions (--sim-mode goes in its SinkOptions)."""
    from controller.session_options import RetargetOptions

    return RetargetOptions(legs=None if args.legs == "none" else args.legs)
