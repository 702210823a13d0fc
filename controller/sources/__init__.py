"""Actor sources: file replay, the UDP stream and ROS 2 TF; `open_source(spec)` picks one."""

from __future__ import annotations

from controller.errors import ControllerError
from controller.sources.replay import FileSource, load_actor
from controller.sources.sequencer import ActorFrame, Sequencer
from controller.sources.udp import UdpSource, parse_address

__all__ = ["ActorFrame", "FileSource", "Sequencer", "UdpSource", "load_actor", "open_source"]


def open_source(spec: str, clock, keys: list[str] | None = None, fps: float = 30.0,
                loop: bool = False, ros2=None):
    """'udp://HOST:PORT', 'ros2:/TOPIC[?prefix=actor/&fps=30]' (TF; `ros2`: Ros2Options
    for the domain and QoS) or a clip path (.h5 / .npz / .npy / recording .jsonl)."""
    if spec.startswith("ros2:"):
        from controller.sources.ros2 import Ros2Source, parse_spec

        if clock.virtual:
            raise ControllerError("a ROS 2 stream runs in real time; drop --fast")
        topic, prefix, rate = parse_spec(spec)
        return Ros2Source(topic, prefix, rate, options=ros2, clock=clock)
    if spec.startswith("udp://"):
        if clock.virtual:
            raise ControllerError("a network stream runs in real time; drop --fast")
        host, port = parse_address(spec[len("udp://"):])
        return UdpSource(host, port, clock=clock)
    if "://" in spec:
        raise ControllerError(f"source {spec!r}: unknown scheme; use udp://HOST:PORT, ros2:/TOPIC or a file path")
    actor, _ = load_actor(spec, keys)
    return FileSource(actor, clock, fps=fps, loop=loop, name=spec)
