"""`reactor run` stopped every documented way (Ctrl-C, SIGTERM, SIGUSR1, the key, an e-stop
packet), as a user does it, black-box: each holds, turns torque off, prints the report and
exits with its own documented status; `stopped_by` is in the report and the recording."""

from __future__ import annotations

import json
import os
import pty
import signal
import subprocess
import sys
import threading
import time

import pytest

from controller.loop_bench import free_port
from controller.sinks.recorder import read_recording
from controller.sources import frame as wire
from controller.sources.replay import load_actor
from controller.stops import EXIT_STATUS, exit_status, help_text

CLIP = "controller/data/demo_actor.h5"


def stream(port, stop: threading.Event, estop_after: float | None = None):
    actor, _ = load_actor(CLIP, None)
    import socket

    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0, n = time.perf_counter(), 0
    while not stop.is_set():
        tx.sendto(wire.encode(n, time.perf_counter(), actor[n % len(actor)]), ("127.0.0.1", port))
        if estop_after is not None and time.perf_counter() - t0 > estop_after:
            tx.sendto(wire.encode_command(wire.KIND_ESTOP, n, time.perf_counter()), ("127.0.0.1", port))
            estop_after = None
        n += 1
        time.sleep(1 / 30)
    tx.close()


WAYS = {  # how -> (stopped_by, exit status)
    "sigint": ("signal SIGINT", 130),
    "sigterm": ("signal SIGTERM", 0),
    "sigusr1": ("estop: signal SIGUSR1", 3),
    "key": ("estop: key 'e'", 3),
    "packet": ("estop: stream command", 3),
}


def test_the_documented_table_is_the_one_the_code_uses():
    assert {w: exit_status(s) for w, (s, _) in WAYS.items()} == {w: c for w, (_, c) in WAYS.items()}
    assert EXIT_STATUS["fault"] not in (EXIT_STATUS["estop"], 0)  # a fault is not an operator stop
    rows = {w[0]: w[-1] for w in map(str.split, help_text().splitlines()) if w and w[0] in EXIT_STATUS}
    assert rows == {k: str(v) for k, v in EXIT_STATUS.items()}
    out = subprocess.run([sys.executable, "-m", "controller.cli", "run", "--help"], capture_output=True,
                         text=True, env={**os.environ, "COLUMNS": "200"})
    assert help_text().splitlines()[2].strip() in out.stdout  # the table is in --help


@pytest.mark.parametrize("how", list(WAYS))
def test_each_way_of_stopping_reactor_run(tmp_path, how):
    port = free_port()
    report, record = tmp_path / "run.json", tmp_path / "run.jsonl"
    master, slave = pty.openpty()
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", "run", "--source", f"udp://127.0.0.1:{port}",
                          "--robot", "op3", "--sink", "virtual", "--seconds", "90", "--keys", "--rt-priority", "0",
                          "--no-model-process",  # a worker starved on a loaded machine would fault-stop first
                          "--record", str(record), "--report", str(report)],
                         stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    os.close(slave)
    stop = threading.Event()
    th = threading.Thread(target=stream, args=(port, stop, None), daemon=True)
    th.start()
    try:
        deadline = time.perf_counter() + 60
        while time.perf_counter() < deadline and (not record.exists()
                                                  or b'"kind":"command"' not in record.read_bytes()):
            time.sleep(0.1)  # until the loop commands the robot
        assert p.poll() is None, p.communicate()[1][-2000:]
        time.sleep(1.0)
        t_stop = time.perf_counter()
        if how == "sigint":
            os.killpg(p.pid, signal.SIGINT)  # Ctrl-C: the whole foreground group, model worker too
        elif how == "sigterm":
            os.killpg(p.pid, signal.SIGTERM)
        elif how == "sigusr1":
            os.kill(p.pid, signal.SIGUSR1)
        elif how == "key":
            os.write(master, b"e")
        else:
            stop.set()
            th.join()
            th = threading.Thread(target=stream, args=(port, threading.Event(), 0.0), daemon=True)
            th.start()
        out, err = p.communicate(timeout=60)
        elapsed = time.perf_counter() - t_stop
    finally:
        stop.set()
        os.close(master)
        if p.poll() is None:
            p.kill()
    stopped, code = WAYS[how]
    assert p.returncode == code, err[-2000:]
    rep = json.loads(out[out.index("{"):])  # the report on stdout
    assert rep == json.loads(report.read_text())
    assert rep["stopped_by"] == stopped and rep["exit_status"] == code
    assert [e["reason"] for e in rep["events"] if e["what"] == "stop"] == [stopped.removeprefix("estop: ")]
    assert rep["sinks"][0]["fault"] is None and "cycle failed" not in err and "Traceback" not in err
    end = read_recording(record).end
    assert end["stopped_by"] == stopped and end["exit_status"] == code
    assert elapsed < 20
