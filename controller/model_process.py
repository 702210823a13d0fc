"""The model stage in its own process, so that its token steps never hold the loop's
interpreter lock.

`ModelProcess` starts a worker (multiprocessing, "spawn": a fresh interpreter, nothing
inherited from the loop's threads) that loads the same model with the same seed as the
in-process `InProcessModel` (torch at 1 thread) and runs it. Actor frames go to it over a
pipe as they arrive; it answers every push with the reactor frames that push completed
(often none), tagged with the actor frame index each answers; pushes and resets are
handled in the order sent, so answers to frames sent before a reset (a new segment) come
back as they would in-process, and the loop ignores them for commands. The loop never waits on
it: `submit` sends, `collect` takes whatever has come back; `wait` blocks at most the
time it is given (the loop uses it only while an answer is due, in slices).

Bounded: at most `max_inflight` frames unanswered; beyond that `submit` waits for the
worker (the wait is part of the tick, so an overloaded worker shows as deadline misses,
never as a silent backlog). A worker that dies, raises, or leaves an answer overdue by
`answer_timeout` [s] raises `ModelWorkerError` in the loop. `close()` stops it (a stop
message, then terminate, then kill) and reports its CPU time and compute per token.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import resource
import signal
import time
import traceback
from collections import deque

import numpy as np

from controller.errors import ControllerError
from controller.model_stage import InProcessModel, given_model, load_model
from controller.realtime import enter


class ModelWorkerError(ControllerError):
    """The model worker process died, failed or stopped answering."""


def _os_threads() -> int | None:
    try:
        for line in open("/proc/self/status"):
            if line.startswith("Threads:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def _send_error(conn, e: BaseException) -> None:
    """The worker's last message: the error with its traceback; then the pipe closes."""
    try:
        conn.send(("error", f"{type(e).__name__}: {e}", traceback.format_exc()))
    finally:
        conn.close()


def _worker(conn, model_path, given, size: str, seed: int, threads: int, rt_priority: int = 0) -> None:
    """The worker's main: load, say "ready", then answer pushes until "stop" or EOF."""
    # The loop owns the e-stop, Ctrl-C and SIGTERM (a service manager signals the whole
    # group); the worker stops when told or when the pipe closes.
    for sig in (signal.SIGINT, signal.SIGUSR1, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    try:
        import torch

        try:
            torch.set_num_interop_threads(threads)
        except RuntimeError:
            pass
        if given is not None:
            model, info = given_model(*given, threads=threads)
        else:
            model, info = load_model(model_path, size=size, seed=seed, threads=threads)
        stage = InProcessModel(model, seed=seed, reanchor=info.trained, untrained=not info.trained)
        gc.collect()
        gc.freeze()  # torch and the model: out of every later collection (as the loop does)
        rt = enter(rt_priority)  # after loading: the load is no business of real time
        conn.send(("ready", info._asdict(), os.getpid(), rt))
    except BaseException as e:  # noqa: BLE001 - everything goes back to the loop
        _send_error(conn, e)
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the loop is gone: nothing to answer
            return
        try:
            kind = msg[0]
            if kind == "push":
                _, seq, first, poses = msg
                t = time.perf_counter()
                out = stage.push(first, poses)
                dt = time.perf_counter() - t
                if out:
                    conn.send(("out", seq, (out[0][0], np.stack([p for _, p in out])), dt))
                else:
                    conn.send(("out", seq, None, dt))
            elif kind == "reset":
                stage.reset(msg[1])
            elif kind == "stop":
                ru = resource.getrusage(resource.RUSAGE_SELF)
                conn.send(("bye", {"cpu_s": round(ru.ru_utime + ru.ru_stime, 3),
                                   "os_threads": _os_threads(),
                                   "torch_threads": torch.get_num_threads(),
                                   "reanchors": stage.stream.reanchors}))
                conn.close()
                return
            else:
                raise ValueError(f"unknown message {kind!r}")
        except BaseException as e:  # noqa: BLE001
            _send_error(conn, e)
            return


class ModelProcess:
    """A `controller.stages.ModelStage` backed by a worker process (`r` is known once
    `wait_ready()` has returned)."""

    in_process = False

    def __init__(self, model: str | None = None, seed: int = 0, size: str = "nano", threads: int = 1,
                 given: tuple | None = None, max_inflight: int = 30,
                 answer_timeout: float = 5.0, start_timeout: float = 120.0,
                 context: str = "spawn", rt_priority: int = 0):
        self.max_inflight, self.answer_timeout, self.start_timeout = max_inflight, answer_timeout, start_timeout
        ctx = mp.get_context(context)
        self._conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker, name="reactor-model",
                                args=(child, model, given, size, seed, threads, rt_priority),
                                daemon=True)
        self.proc.start()
        child.close()  # only the worker holds its end: its death reads as EOF here
        self.info: dict | None = None
        self.realtime: dict | None = None  # the worker's scheduling (controller.realtime)
        self.r: int | None = None
        self.lag: int | None = None
        self.pid = self.proc.pid
        self._seq = 0
        self._inflight: deque[tuple[int, float, int]] = deque()  # (seq, sent at, frames)
        self._out: list[tuple[int, np.ndarray]] = []
        self.compute_s: list[float] = []  # worker time per push that completed tokens
        self.tokens = 0
        self._closed = False
        self._final: dict = {}

    # -- start ---------------------------------------------------------------------------
    def wait_ready(self) -> dict:
        """Block until the worker has loaded the model; its ModelInfo as a dict."""
        if self.info is not None:
            return self.info
        deadline = time.perf_counter() + self.start_timeout
        while not self._conn.poll(0.1):
            if not self.proc.is_alive():
                self._died("while loading the model")
            if time.perf_counter() > deadline:
                self.close()
                raise ModelWorkerError(f"model worker (pid {self.pid}) did not load the model within "
                                       f"{self.start_timeout:.0f} s")
        msg = self._recv("while loading the model")
        if msg[0] != "ready":
            self._unexpected(msg)
        self.info, self.realtime = msg[1], msg[3]
        self.r = int(self.info["r"])
        self.lag = int(self.info["lag"])
        return self.info

    # -- the stage surface ---------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Pushes not yet answered."""
        return len(self._inflight)

    def reset(self, start: int) -> None:
        self._send(("reset", start))

    def submit(self, first_index: int, poses) -> None:
        poses = np.ascontiguousarray(poses, np.float32)
        while self._inflight and sum(n for *_, n in self._inflight) + len(poses) > self.max_inflight:
            self.wait(self.answer_timeout)  # back-pressure: part of this tick's work
            self._check_overdue()
        self._seq += 1
        self._inflight.append((self._seq, time.perf_counter(), len(poses)))
        self._send(("push", self._seq, first_index, poses))

    def collect(self) -> list[tuple[int, np.ndarray]]:
        """The reactor frames that have come back since the last call: [(actor index, pose)]."""
        self._drain()
        self._check_overdue()
        out, self._out = self._out, []
        return out

    def wait(self, timeout: float) -> bool:
        """Block up to `timeout` [s] for an answer; True when new reactor frames are in."""
        if not self._inflight:
            return bool(self._out)
        try:
            ready = self._conn.poll(max(0.0, timeout))
        except (EOFError, OSError):
            self._died("while the loop waited for it")
        if ready:
            self._drain()
        else:
            self._check_overdue()
        return bool(self._out)

    def stats(self) -> dict:
        a = np.asarray(self.compute_s) * 1e3

        def pct(q):
            return round(float(np.percentile(a, q)), 3) if len(a) else None
        return {"process": "worker", "pid": self.pid, "tokens": self.tokens,
                "compute_ms": {"p50": pct(50), "p99": pct(99),
                               "max": round(float(a.max()), 3) if len(a) else None},
                "realtime": self.realtime, **self._final}

    def close(self) -> dict:
        """Stop the worker: "stop" (it answers with its CPU time), else terminate, else kill."""
        if self._closed:
            return self.stats()
        self._closed = True
        try:
            if self.proc.is_alive():
                self._conn.send(("stop",))
                deadline = time.perf_counter() + 3.0
                while time.perf_counter() < deadline and self._conn.poll(max(0.0, deadline - time.perf_counter())):
                    msg = self._conn.recv()
                    if msg[0] == "bye":
                        self._final = msg[1]
                        break
        except (EOFError, OSError, BrokenPipeError):
            pass
        self.proc.join(timeout=2.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout=2.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout=2.0)
        self._final["exitcode"] = self.proc.exitcode
        self._conn.close()
        return self.stats()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- internals -----------------------------------------------------------------------
    def _send(self, msg) -> None:
        if self._closed:
            raise ModelWorkerError("model worker already stopped")
        try:
            self._conn.send(msg)
        except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
            self._died("when sent frames")

    def _recv(self, when: str):
        try:
            return self._conn.recv()
        except (EOFError, OSError):
            self._died(when)

    def _drain(self) -> None:
        try:
            while self._conn.poll(0):
                self._handle(self._recv("while answering"))
        except (EOFError, OSError):
            self._died("while answering")

    def _handle(self, msg) -> None:
        if msg[0] != "out":
            self._unexpected(msg)
        _, seq, out, dt = msg
        while self._inflight and self._inflight[0][0] <= seq:
            self._inflight.popleft()
        if out is not None:
            k0, poses = out
            self._out.extend((k0 + j, poses[j]) for j in range(len(poses)))
            self.compute_s.append(dt)
            self.tokens += len(poses) // (self.r or 1)

    def _check_overdue(self) -> None:
        if self._inflight and time.perf_counter() - self._inflight[0][1] > self.answer_timeout:
            alive = self.proc.is_alive()
            self._kill()
            raise ModelWorkerError(f"model worker (pid {self.pid}) {'alive but ' if alive else ''}gave no "
                                   f"answer within {self.answer_timeout:g} s")

    def _kill(self) -> None:
        """A hung worker gets no polite stop: kill it and reap it."""
        self._closed = True
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=2.0)
        self._final["exitcode"] = self.proc.exitcode
        self._conn.close()

    def _unexpected(self, msg):
        if msg[0] == "error":
            self.close()
            raise ModelWorkerError(f"model worker (pid {self.pid}) failed: {msg[1]}\n{msg[2].rstrip()}")
        self.close()
        raise ModelWorkerError(f"model worker (pid {self.pid}) sent an unexpected {msg[0]!r} message")

    def _died(self, when: str):
        self.proc.join(timeout=1.0)
        code = self.proc.exitcode
        self._closed = True
        try:
            self._conn.close()
        except OSError:
            pass
        if code is None:
            how = "still running"
        elif code < 0:
            try:
                how = f"killed by signal {signal.Signals(-code).name}"
            except ValueError:
                how = f"killed by signal {-code}"
        else:
            how = f"exit code {code}"
        raise ModelWorkerError(f"model worker (pid {self.pid}) died {when} ({how})")
