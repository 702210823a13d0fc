"""`reactor replay RECORDING`: render a session recording (reactor run --record, or the
demo's demo.jsonl) to a video: the actor as it arrived and the robot as commanded.

--rrd OUT.rrd writes a rerun recording of it instead (open it with `rerun OUT.rrd`): the
robot's MuJoCo scene, the actor's and the generated reactor's skeletons, latency, stage
times, safety clamps and the state over the session's time (controller/sinks/rerun.py);
with --out as well, both. --view [HOST:]PORT plays it back in the live web view at the
pace it was recorded (controller/sinks/view.py)."""

from __future__ import annotations

from controller.cli import loop_options


def register(subparsers) -> None:
    import argparse

    p = subparsers.add_parser("replay", help="render a session recording to video, a rerun recording or "
                              "the live view", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("recording", help="recording file (.jsonl)")
    p.add_argument("--out", help="video path (default: the recording's name with .mp4)")
    p.add_argument("--width", type=int, default=640, help="video width (default: 640)")
    p.add_argument("--height", type=int, default=480, help="video height (default: 480)")
    p.add_argument("--every", type=int, default=1, help="render every n-th frame (default: 1)")
    p.add_argument("--rrd", help="write a rerun recording (.rrd) here instead of the video "
                                 "(both with --out)")
    loop_options.add_view(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    import numpy as np

    from controller.errors import ControllerError
    from controller.session import write_session_video
    from controller.sinks.recorder import read_recording
    from retarget.robots import load_robot
    from sim.scene import build_scene, place_actor

    rec = read_recording(args.recording)
    if not len(rec.q):
        raise ControllerError(f"{args.recording}: no joint commands recorded")
    torn = ", the recording ends torn (the session was killed)" if rec.torn or rec.end is None else ""
    if args.rrd:
        from controller.sinks.rerun import write_rrd

        info = write_rrd(rec, args.rrd)
        print(f"wrote {args.rrd}: {info['commands']} commands, {info['actor_frames']} actor frames, "
              f"{info['reactor_frames']} reactor frames{torn}; open it with: rerun {args.rrd}")
    if args.view:
        from controller.sinks.view import LiveView, play_recording

        view = LiveView(args.view, rec.header["robot"], float(rec.header.get("root_scale", 1.0)),
                        linger=args.view_linger)
        print(f"reactor replay: live view at {view.url}", flush=True)
        try:
            play_recording(rec, view)
        finally:
            m = view.close()
        print(f"played {len(rec.q)} commands to the view ({m['dropped']} updates dropped)")
    if (args.rrd or args.view) and not args.out:
        return 0
    robot = load_robot(rec.header["robot"])
    scale = float(rec.header.get("root_scale", 1.0))
    scene = build_scene(robot, actor=len(rec.actor) > 0, actor_scale=scale, width=args.width, height=args.height)
    qpos = np.tile(robot.model.qpos0, (len(rec.q), 1))
    qpos[:, 0:3], qpos[:, 3:7] = rec.root[:, :3], rec.root[:, 3:]
    qpos[:, robot.qpos_index] = rec.q
    actor = None
    if len(rec.actor):
        # the actor frame that had last arrived when each command went out
        idx = np.clip(np.searchsorted(rec.actor_t, rec.q_t, side="right") - 1, 0, len(rec.actor) - 1)
        actor = list(place_actor(rec.actor[idx], scale))
    out = args.out or str(Path(args.recording).with_suffix(".mp4"))
    write_session_video(scene, qpos, actor or [None] * len(qpos), out, args.width, args.height,
                        every=args.every, fast=True)
    print(f"wrote {out}: {len(rec.q)} commands, {len(rec.actor)} actor frames"
          f"{_ending(rec)}")
    return 0


def _ending(rec) -> str:
    """How the recording ends, as the reader found it."""
    if rec.torn:
        return "; its last line is torn (the session was killed mid-write; that line is skipped)"
    if rec.end is None:
        return "; it has no end line (the session was killed; every line written is intact)"
    return f"; the session stopped: {rec.end.get('stopped_by')}"
