"""`reactor send CLIP --to HOST:PORT`: stream a clip's actor at 30 Hz, as the controller's
UDP frames (the binary frame of controller/sources/frame.py, or --format json), or as a
mocap stream to test the `vmc://` and `bvh://` sources with:

    reactor send clip.h5 --format vmc --to 127.0.0.1:39539       # VMC bundles over UDP
    reactor send clip.h5 --format bvh --skeleton performer.bvh --to 127.0.0.1:7002
        # BVH broadcast: writes the performer's BVH export (the hierarchy the stream lacks),
        # then serves the motion lines over TCP to the receiver that connects, as Axis
        # Studio does (`reactor run --source 'bvh://127.0.0.1:7002?skeleton=performer.bvh'`);
        # --transport udp sends them as datagrams instead (bvh://...&transport=udp)
"""

from __future__ import annotations

import argparse
import time

FORMATS = ("frame", "json", "vmc", "bvh")


def register(subparsers) -> None:
    p = subparsers.add_parser("send", help="stream a clip's actor over UDP to a running controller",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("clip", help="clip file: .h5 (ReGenNet), .npz/.npy [T,56,3|6], a recording .jsonl, "
                                "or a mocap file (.bvh, AMASS .npz)")
    p.add_argument("--to", default="127.0.0.1:9000",
                   help="receiver HOST:PORT (default: 127.0.0.1:9000); with --format bvh over TCP, the "
                        "address to serve on")
    p.add_argument("--key", action="append", dest="keys", help="HDF5 clip key (repeatable; default: the first)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate [Hz] (default: 30)")
    p.add_argument("--format", choices=FORMATS, default="frame",
                   help="frame (default), json, vmc (VMC over OSC) or bvh (BVH broadcast)")
    p.add_argument("--json", action="store_true", help="the same as --format json")
    p.add_argument("--skeleton", help="--format bvh: write the performer's BVH hierarchy here (required)")
    p.add_argument("--names", default="smplx", help="--format bvh: joint naming (smplx, mixamo, cmu, xsens; "
                                                   "default: smplx)")
    p.add_argument("--transport", choices=("tcp", "udp"), default="tcp",
                   help="--format bvh: serve TCP (default) or send UDP datagrams")
    p.add_argument("--wait", type=float, default=30.0,
                   help="--format bvh over TCP: seconds to wait for the receiver (default: 30)")
    p.add_argument("--loop", action="store_true", help="repeat the clip")
    p.add_argument("--seconds", type=float, help="stop after this many seconds")
    p.add_argument("--end", action="store_true", help="send an end-of-stream packet when done (frame, json)")
    p.add_argument("--estop-after", type=float, help="send an e-stop packet after this many seconds (frame, json)")
    p.set_defaults(func=run)


def _paced(actor, fps: float, loop: bool, seconds: float | None, on_time=None):
    """(n, wall time, pose) on the wall clock at `fps`; `on_time(elapsed)` before each."""
    t0 = time.perf_counter()
    n = 0
    while loop or n < len(actor):
        due = t0 + n / fps
        now = time.perf_counter()
        if seconds is not None and now - t0 >= seconds:
            return
        if on_time is not None:
            on_time(n, now - t0)
        if due > now:
            time.sleep(due - now)
        yield n, time.perf_counter(), actor[n % len(actor)]
        n += 1


def send_frames(actor, to: tuple[str, int], fps: float = 30.0, as_json: bool = False, loop: bool = False,
                seconds: float | None = None, end: bool = False, estop_after: float | None = None) -> int:
    """Send the controller's frames paced on the wall clock; returns how many were sent."""
    import socket

    from controller.sources import frame as wire

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    estop = [estop_after]

    def on_time(n, elapsed):
        if estop[0] is not None and elapsed >= estop[0]:
            sock.sendto(wire.encode_command(wire.KIND_ESTOP, n, time.perf_counter()), to)
            estop[0] = None

    n = 0
    try:
        for n, ts, pose in _paced(actor, fps, loop, seconds, on_time):
            sock.sendto(wire.encode_json(n, ts, pose) if as_json else wire.encode(n, ts, pose), to)
            n += 1
        if end:
            sock.sendto(wire.encode_command(wire.KIND_END, n, time.perf_counter()), to)
    finally:
        sock.close()
    return n


def send_vmc(actor, to: tuple[str, int], fps: float = 30.0, loop: bool = False, seconds: float | None = None) -> int:
    """VMC performer bundles (OK, T, Root/Pos, every Bone/Pos) over UDP; how many were sent."""
    import socket

    from controller.sources.vmc import encode_vmc

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = 0
    try:
        for n, _, pose in _paced(actor, fps, loop, seconds):
            sock.sendto(encode_vmc(pose, n / fps), to)  # /VMC/Ext/T: the clip's own clock
            n += 1
    finally:
        sock.close()
    return n


def send_bvh(actor, to: tuple[str, int], skeleton: str, names: str = "smplx", transport: str = "tcp",
             fps: float = 30.0, loop: bool = False, seconds: float | None = None, wait: float = 30.0) -> int:
    """BVH broadcast: the performer's hierarchy written to `skeleton`, then one motion line
    per frame ("0 Avatar00 v1 ... ||"), served over TCP to one receiver or sent over UDP."""
    import socket
    from pathlib import Path

    from controller.errors import ControllerError
    from controller.sources.bvh_stream import format_frame
    from marrs.mocap.bvh import parse_bvh
    from marrs.mocap.retarget import smplx_to_bvh

    text = smplx_to_bvh(actor.astype("float64"), fps=fps, names=names)
    Path(skeleton).write_text(text)
    motion = parse_bvh(text).motion
    n = 0
    if transport == "udp":
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for n, _, _ in _paced(motion, fps, loop, seconds):
                sock.sendto(format_frame(motion[n % len(motion)]), to)
                n += 1
        finally:
            sock.close()
        return n
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        srv.bind(to)
    except OSError as e:
        srv.close()
        raise ControllerError(f"cannot serve BVH broadcast on {to[0]}:{to[1]} ({e.strerror})") from None
    srv.listen(1)
    srv.settimeout(wait)
    try:
        try:
            conn, _ = srv.accept()
        except TimeoutError:
            raise ControllerError(f"no receiver connected to {to[0]}:{to[1]} within {wait:g} s") from None
        with conn:
            try:
                for n, _, _ in _paced(motion, fps, loop, seconds):
                    conn.sendall(format_frame(motion[n % len(motion)]))
                    n += 1
            except (BrokenPipeError, ConnectionResetError):
                pass  # the receiver left: what it took is what was sent
    finally:
        srv.close()
    return n


def run(args) -> int:
    from controller.errors import ControllerError
    from controller.sources import load_actor, parse_address

    fmt = "json" if args.json else args.format
    if fmt in ("vmc", "bvh") and (args.end or args.estop_after is not None):
        raise ControllerError(f"--end and --estop-after are packets of the controller's own frames; "
                              f"a {fmt} stream has none")
    if fmt == "bvh" and not args.skeleton:
        raise ControllerError("--format bvh needs --skeleton PATH: the performer's hierarchy the "
                              "receiver reads (bvh://HOST:PORT?skeleton=PATH)")
    actor, parts = load_actor(args.clip, args.keys)
    to = parse_address(args.to)
    if fmt == "vmc":
        n = send_vmc(actor, to, args.fps, args.loop, args.seconds)
    elif fmt == "bvh":
        n = send_bvh(actor, to, args.skeleton, args.names, args.transport, args.fps, args.loop, args.seconds,
                     args.wait)
    else:
        n = send_frames(actor, to, args.fps, fmt == "json", args.loop, args.seconds, args.end, args.estop_after)
    print(f"sent {n} {fmt} frames of {', '.join(k for k, _ in parts)} to {to[0]}:{to[1]}")
    return 0
