"""`reactor send CLIP --to HOST:PORT`: stream a clip's actor as UDP frames at 30 Hz
(the binary frame of controller/sources/frame.py, or --json)."""

from __future__ import annotations

import time


def register(subparsers) -> None:
    p = subparsers.add_parser("send", help="stream a clip's actor over UDP to a running controller",
                              description=__doc__)
    p.add_argument("clip", help="clip file: .h5 (ReGenNet), .npz/.npy [T,56,3|6] or a recording .jsonl")
    p.add_argument("--to", default="127.0.0.1:9000", help="controller address HOST:PORT (default: 127.0.0.1:9000)")
    p.add_argument("--key", action="append", dest="keys", help="HDF5 clip key (repeatable; default: the first)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate [Hz] (default: 30)")
    p.add_argument("--json", action="store_true", help="send the JSON variant instead of binary frames")
    p.add_argument("--loop", action="store_true", help="repeat the clip")
    p.add_argument("--seconds", type=float, help="stop after this many seconds")
    p.add_argument("--end", action="store_true", help="send an end-of-stream packet when done")
    p.add_argument("--estop-after", type=float, help="send an e-stop packet after this many seconds")
    p.set_defaults(func=run)


def send_frames(actor, to: tuple[str, int], fps: float = 30.0, as_json: bool = False, loop: bool = False,
                seconds: float | None = None, end: bool = False, estop_after: float | None = None) -> int:
    """Send frames paced on the wall clock; returns how many were sent."""
    import socket

    from controller.sources import frame as wire

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.perf_counter()
    n = 0
    try:
        while True:
            if not loop and n >= len(actor):
                break
            due = t0 + n / fps
            now = time.perf_counter()
            if seconds is not None and now - t0 >= seconds:
                break
            if estop_after is not None and now - t0 >= estop_after:
                sock.sendto(wire.encode_command(wire.KIND_ESTOP, n, now), to)
                estop_after = None
            if due > now:
                time.sleep(due - now)
            pose = actor[n % len(actor)]
            ts = time.perf_counter()
            data = wire.encode_json(n, ts, pose) if as_json else wire.encode(n, ts, pose)
            sock.sendto(data, to)
            n += 1
        if end:
            sock.sendto(wire.encode_command(wire.KIND_END, n, time.perf_counter()), to)
    finally:
        sock.close()
    return n


def run(args) -> int:
    from controller.sources import load_actor, parse_address

    actor, parts = load_actor(args.clip, args.keys)
    to = parse_address(args.to)
    n = send_frames(actor, to, args.fps, args.json, args.loop, args.seconds, args.end, args.estop_after)
    print(f"sent {n} frames of {', '.join(k for k, _ in parts)} to {to[0]}:{to[1]}")
    return 0
