"""A virtual chain in a child process, driven from this one.

    with ChainProcess() as proc:                       # one child, many chains
        chain = proc.new_chain([1, 2, 3], return_delay=0)
        port = dynamixel_sdk.PortHandler(chain.path)   # its pty
        chain.faults.drop(1)                           # runs in the child
        chain.servos[2].get(Reg.LED)                   # -> the value, from the child

The chain answers from the child's own interpreter, so nothing in this process (a
cyclic-GC pass over a large heap, a busy thread holding the interpreter lock) can hold
up a reply past the SDK's timeout. `new_chain` replaces the child's chain (and its pty)
with a fresh one, so a test module pays for one process start, not one per test.

A `RemoteChain` is a path into the child's `VirtualChain`: attributes and items extend
the path, and a call runs it there, under the chain's lock, and brings the result (or
the exception) back by pickle. Only calls cross: `chain.faults.set_offline(2)`,
`chain.inject(3, HardwareError.OVERLOAD, time.perf_counter())` (perf_counter is the
system-wide monotonic clock, the same in both processes), `chain.servos[1].get(reg)`.
The child exits when its stdin closes (this process gone) or on `close()`.
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

from sim.errors import SimError

_LEN = struct.Struct(">I")


def _send(stream, obj) -> None:
    data = pickle.dumps(obj)
    stream.write(_LEN.pack(len(data)) + data)
    stream.flush()


def _receive(stream):
    head = stream.read(_LEN.size)
    if len(head) < _LEN.size:
        raise EOFError
    (n,) = _LEN.unpack(head)
    return pickle.loads(stream.read(n))


class ChainProcess:
    """`python -m sim.dxl.remote`: serves one VirtualChain on a pty at a time."""

    def __init__(self, timeout_s: float = 10.0):
        self.timeout_s = timeout_s
        self.proc: subprocess.Popen | None = None

    def start(self) -> ChainProcess:
        # the child imports the same sim/ as this process, whatever else is installed
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
        self.proc = subprocess.Popen([sys.executable, "-m", "sim.dxl.remote"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=env)
        return self

    def __enter__(self) -> ChainProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def request(self, *message) -> Any:
        if self.proc is None or self.proc.poll() is not None:
            raise SimError(f"the chain process is not running (exit status {self.proc and self.proc.poll()})")
        _send(self.proc.stdin, message)
        try:
            ok, value = _receive(self.proc.stdout)
        except EOFError:
            raise SimError(f"the chain process ended (exit status {self.proc.wait(self.timeout_s)})") from None
        if not ok:
            raise value
        return value

    def new_chain(self, ids, baud: int | None = None, batch_s: float = 0.0, **chain_kwargs) -> RemoteChain:
        """A fresh VirtualChain(ids, **chain_kwargs) served by a fresh VirtualBus(baud) in the
        child (the previous one closed); its pty is `.path` of the result."""
        path = self.request("new", list(ids), chain_kwargs, baud, batch_s)
        return RemoteChain(self, path, ())

    def close(self) -> None:
        proc, self.proc = self.proc, None
        if proc is None:
            return
        if proc.poll() is None:
            try:
                proc.stdin.close()  # the child's loop ends on EOF and closes its bus
                proc.wait(self.timeout_s)
            except (OSError, subprocess.TimeoutExpired):
                proc.kill()
                proc.wait(self.timeout_s)
        proc.stdout.close()


class RemoteChain:
    """A path into the child's chain (see the module's doc); `.path` is the chain's pty."""

    def __init__(self, owner: ChainProcess, path: str, steps: tuple):
        object.__setattr__(self, "_owner", owner)
        object.__setattr__(self, "path", path)
        object.__setattr__(self, "_steps", steps)

    def __getattr__(self, name: str) -> RemoteChain:
        if name.startswith("__"):
            raise AttributeError(name)
        return RemoteChain(self._owner, self.path, (*self._steps, ("attr", name)))

    def __getitem__(self, key) -> RemoteChain:
        return RemoteChain(self._owner, self.path, (*self._steps, ("item", key)))

    def __setattr__(self, name: str, value) -> None:
        raise SimError("set attributes of the remote chain through a call (attributes cross only as calls)")

    def __call__(self, *args, **kwargs):
        return self._owner.request("call", self._steps, args, kwargs)

    def __repr__(self) -> str:
        return f"RemoteChain({self.path!r}, {''.join(_show(s) for s in self._steps) or 'chain'})"


def _show(step) -> str:
    kind, key = step
    return f".{key}" if kind == "attr" else f"[{key!r}]"


def _resolve(chain, steps):
    obj = chain
    for kind, key in steps:
        obj = getattr(obj, key) if kind == "attr" else obj[key]
    return obj


def serve(stdin=None, stdout=None) -> int:
    """The child's loop: one request at a time from stdin, each answer to stdout."""
    from sim.dxl.chain import VirtualChain
    from sim.dxl.link import VirtualBus

    stdin = stdin or sys.stdin.buffer
    stdout = stdout or sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing else may write into the answers
    chain, bus = None, None
    try:
        while True:
            try:
                message = _receive(stdin)
            except EOFError:
                return 0
            try:
                if message[0] == "new":
                    _, ids, kwargs, baud, batch_s = message
                    if bus is not None:
                        bus.close()
                        chain, bus = None, None
                    chain = VirtualChain(ids, **kwargs)
                    bus = VirtualBus(chain, baud=baud, batch_s=batch_s).start()
                    answer = bus.path
                elif message[0] == "call":
                    _, steps, args, kwargs = message
                    if chain is None:
                        raise SimError("no chain yet: new_chain() first")
                    if bus.error is not None:
                        raise SimError(f"the chain's pty thread failed: {bus.error!r}")
                    with chain.lock:
                        answer = _resolve(chain, steps)(*args, **kwargs)
                else:
                    raise SimError(f"unknown request {message[0]!r}")
                reply = (True, answer)
            except Exception as e:  # noqa: BLE001 - goes back to the caller, raised there
                reply = (False, e)
            try:
                _send(stdout, reply)
            except (pickle.PicklingError, TypeError, AttributeError) as e:
                _send(stdout, (False, SimError(f"the answer does not cross processes: {e!r}")))
    finally:
        if bus is not None:
            bus.close()


if __name__ == "__main__":
    sys.exit(serve())
