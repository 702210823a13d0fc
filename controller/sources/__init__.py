"""Actor sources: file replay, the UDP stream, mocap streams (VMC, BVH broadcast), ROS 2
TF; `open_source(spec)` picks one."""

from __future__ import annotations

from controller.errors import ControllerError
from controller.sources.capture import CaptureSource
from controller.sources.replay import FileSource, load_actor
from controller.sources.ros2 import Ros2Source, parse_spec
from controller.sources.sequencer import ActorFrame, Sequencer
from controller.sources.stream import split_spec
from controller.sources.udp import UdpSource, parse_address
from marrs.mocap.files import parse_options

__all__ = ["ActorFrame", "FileSource", "Sequencer", "UdpSource", "load_actor", "open_source"]


def open_source(spec: str, clock, keys: list[str] | None = None, fps: float = 30.0,
                loop: bool = False, ros2=None):
    """'udp://HOST:PORT', 'vmc://HOST:PORT', 'bvh://HOST:PORT?skeleton=FILE.bvh',
    'ros2:/TOPIC[?prefix=actor/&fps=30]' (TF; `ros2`: Ros2Options for the domain and QoS),
    'camera:N', 'video:FILE' (through the capture process) or a clip path (.h5 / .npz /
    .npy / recording .jsonl / .bvh / AMASS .npz)."""
    if spec.startswith("ros2:"):
        if clock.virtual:
            raise ControllerError("a ROS 2 stream runs in real time; drop --fast")
        topic, prefix, rate = parse_spec(spec)
        return Ros2Source(topic, prefix, rate, options=ros2, clock=clock)
    for kind in ("camera", "video"):
        if spec.startswith(kind + ":"):
            if clock.virtual:
                raise ControllerError(f"a {kind} runs in real time; drop --fast")

            what = spec[len(kind) + 1:]
            if kind == "camera" and not what.isdigit():
                raise ControllerError(f"source {spec!r}: camera:N takes a device number, e.g. camera:0")
            return CaptureSource(kind, what, clock=clock)
    scheme = spec.partition("://")[0] if "://" in spec else None
    if scheme in ("vmc", "bvh"):
        return _mocap_stream(spec, scheme, clock)
    if spec.startswith("udp://"):
        if clock.virtual:
            raise ControllerError("a network stream runs in real time; drop --fast")
        host, port = parse_address(spec[len("udp://"):])
        return UdpSource(host, port, clock=clock)
    if "://" in spec:
        raise ControllerError(f"source {spec!r}: unknown scheme; use udp://HOST:PORT, vmc://HOST:PORT, "
                              "bvh://HOST:PORT?skeleton=FILE.bvh, ros2:/TOPIC or a file path")
    actor, _ = load_actor(spec, keys)
    return FileSource(actor, clock, fps=fps, loop=loop, name=spec)


def _mocap_stream(spec: str, scheme: str, clock):
    if clock.virtual:
        raise ControllerError("a network stream runs in real time; drop --fast")
    address, options = split_spec(spec, scheme)
    # Imported here: the camera's capture process imports this package (for the wire format)
    # in its own environment, which lacks python-osc (tests/test_capture.py holds it).
    from controller.sources import bvh_stream, vmc

    if scheme == "vmc":
        if options:
            raise ControllerError(f"source {spec!r}: vmc:// takes no options")
        host, port = parse_address(address or f":{vmc.DEFAULT_PORT}")
        return vmc.VmcSource(host, port, clock=clock)

    host, port = parse_address(address or f":{bvh_stream.DEFAULT_PORT}")
    skeleton = options.pop("skeleton", None)
    transport = options.pop("transport", "tcp")
    if not skeleton:
        raise ControllerError(f"source {spec!r}: the stream carries no hierarchy; name the performer's "
                              "BVH file: bvh://HOST:PORT?skeleton=FILE.bvh")
    fps = options.pop("fps", None)
    opts = parse_options(options)
    if fps is not None:
        try:
            opts["fps"] = float(fps)
        except ValueError:
            raise ControllerError(f"source {spec!r}: fps={fps!r} is not a number") from None
        if not 1.0 <= opts["fps"] <= 1000.0:
            raise ControllerError(f"source {spec!r}: fps={fps} outside 1..1000")
    if "ground" in opts:
        raise ControllerError(f"source {spec!r}: ground= applies to files only")
    return bvh_stream.BvhStreamSource(host, port, skeleton, transport, clock=clock, **opts)
