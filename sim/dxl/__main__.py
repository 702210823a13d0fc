"""Run a virtual chain in its own process: ``python -m sim.dxl --ids 1-20 --baud 2000000``.

Prints ``port <path>`` on stdout once the pty is ready, then serves until
SIGINT/SIGTERM or until stdin closes (so a parent that dies takes it along).
Used by ``reactor bus emulate`` and by the benchmark, which keeps the emulator
out of its own process so the two do not share one interpreter lock.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

from dynamixel.protocol import HardwareError, ids_from_text
from sim.dxl.chain import VirtualChain
from sim.dxl.faults import Fault, FaultKind
from sim.dxl.link import SUPPORTED_BAUDS, VirtualBus


def add_chain_arguments(p: argparse.ArgumentParser, baud: int = 2_000_000) -> None:
    """The emulator's options, shared by `python -m sim.dxl` and `reactor bus emulate`."""
    p.add_argument("--baud", type=int, default=baud, choices=SUPPORTED_BAUDS, metavar="BAUD",
                   help=f"baud rate the wire timing models (default {baud})")
    p.add_argument("--no-wire-timing", action="store_true",
                   help="answer as fast as the pty allows instead of at the baud rate")
    p.add_argument("--return-delay", type=int, default=None,
                   help="Return Delay Time register for every servo, 2 us units (default: 250, the factory value)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault: drop:ID[:COUNT], corrupt:ID[:COUNT], delay:ID:SECONDS[:COUNT], "
                        "offline:ID, overload:ID, overheat:ID (repeatable)")
    p.add_argument("--batch-us", type=float, default=0.0,
                   help="least time between writes to the host [us]; replies due meanwhile go out "
                        "together, late by at most this, never early (default 0)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sim.dxl", description=__doc__.splitlines()[0])
    p.add_argument("--ids", default="1-20", help="servo ids, e.g. '1-20' or '1,2,5-7' (default 1-20)")
    add_chain_arguments(p)
    p.add_argument("--watch-stdin", action="store_true", help="exit when stdin closes")
    return p


def serve(ids: list[int], baud: int, wire_timing: bool, return_delay: int | None,
          faults: list[str], watch_stdin: bool = False, out=sys.stdout, batch_s: float = 0.0) -> int:
    chain = VirtualChain(ids, return_delay=return_delay)
    for text in faults:
        f = Fault.parse(text)
        if f.kind is FaultKind.OVERLOAD:
            chain.inject(f.id, HardwareError.OVERLOAD, time.perf_counter())
        elif f.kind is FaultKind.OVERHEAT:
            chain.inject(f.id, HardwareError.OVERHEATING, time.perf_counter())
        else:
            chain.faults.add(f)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if watch_stdin:
        threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    with VirtualBus(chain, baud=baud if wire_timing else None, batch_s=batch_s) as bus:
        timing = f"wire timing at {baud} baud" if wire_timing else "no wire timing"
        print(f"port {bus.path}", file=out, flush=True)
        print(f"# {len(ids)} virtual XM430-W350 (ids {ids[0]}..{ids[-1]}), {timing}; Ctrl-C to stop",
              file=out, flush=True)
        while not stop.wait(0.2):
            if bus.error is not None:
                raise bus.error
    return 0


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    return serve(ids_from_text(a.ids), a.baud, not a.no_wire_timing, a.return_delay, a.fault, a.watch_stdin,
                 batch_s=a.batch_us * 1e-6)


if __name__ == "__main__":
    sys.exit(main())
