"""Actor sources: file replay and the UDP stream; `open_source(spec)` picks one."""

from __future__ import annotations

from controller.errors import ControllerError
from controller.sources.replay import FileSource, load_actor
from controller.sources.sequencer import ActorFrame, Sequencer
from controller.sources.udp import UdpSource, parse_address

__all__ = ["ActorFrame", "FileSource", "Sequencer", "UdpSource", "load_actor", "open_source"]


def open_source(spec: str, clock, keys: list[str] | None = None, fps: float = 30.0,
                loop: bool = False):
    """'udp://HOST:PORT' or a clip path (.h5 / .npz / .npy / recording .jsonl / .bvh / AMASS .npz)."""
    if spec.startswith("udp://"):
        if clock.virtual:
            raise ControllerError("a network stream runs in real time; drop --fast")
        host, port = parse_address(spec[len("udp://"):])
        return UdpSource(host, port, clock=clock)
    if "://" in spec:
        raise ControllerError(f"source {spec!r}: unknown scheme; use udp://HOST:PORT or a file path")
    actor, _ = load_actor(spec, keys)
    return FileSource(actor, clock, fps=fps, loop=loop, name=spec)
