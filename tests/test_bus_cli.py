"""`reactor bus scan|monitor|emulate|bench` end to end (emulate in a child process)."""

import json
import signal
import subprocess
import sys

import pytest

from controller import cli


def main(argv):
    return cli.main(["bus", *argv])


@pytest.fixture
def emulator():
    proc = subprocess.Popen([sys.executable, "-m", "controller.cli", "bus", "emulate", "--ids", "1-3",
                             "--return-delay", "1", "--fault", "overheat:2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("port "), (line, proc.stderr.read() if proc.poll() is not None else "")
    yield line.split()[1]
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=5) == 0


def test_scan_lists_the_emulated_servos(emulator, capsys):
    assert main(["scan", "--port", emulator, "--ids", "1-4", "--latency-ms", "5"]) == 0
    out = capsys.readouterr().out
    assert "3 servo(s)" in out and "id   2  model  1020 XM430-W350" in out


def test_monitor_reads_without_moving(emulator, capsys, monkeypatch):
    import retarget.robots as robots
    from dynamixel.servo_table import demo_table

    monkeypatch.setattr(robots, "load_servo_table", lambda name: demo_table(range(1, 4)))
    assert main(["monitor", "--port", emulator, "--robot", "x", "--count", "2", "--rate", "50", "--json",
                 "--latency-ms", "5"]) == 0
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(rows) == 2 and rows[0]["joints"] == ["j1", "j2", "j3"]
    assert rows[0]["hardware_error"] == [0, 4, 0]  # overheat:2 -> overheating bit


def test_bad_port_is_a_clear_error(capsys):
    assert main(["scan", "--port", "/dev/no-such-adapter"]) == 2
    assert "cannot open port '/dev/no-such-adapter'" in capsys.readouterr().err


def test_help_explains_every_option(capsys):
    for action in ("scan", "monitor", "emulate", "bench"):
        with pytest.raises(SystemExit):
            main([action, "--help"])
        out = capsys.readouterr().out
        assert "--" in out and "default" in out


def test_bench_prints_json(capsys):
    assert main(["bench", "--bauds", "2000000", "--servos", "4", "--runs", "2", "--seconds", "0.2"]) == 0
    report = json.loads(capsys.readouterr().out)
    sync, fast = report["results"]
    for r in (sync, fast):
        assert r["baud"] == 2_000_000 and r["servos"] == 4 and len(r["sustained_hz_per_run"]) == 2
        assert 0 < r["fraction_of_bound"] and r["cycle_ms_p99"] >= r["cycle_ms_median"]
    assert (sync["read"], fast["read"]) == ("SYNC_READ", "FAST_SYNC_READ")
    # goals (10 + 4 + 4 x 5) + read instruction (10 + 4 + 4) + status: 4 packets of 11 + 10,
    # or one of 10 + 4 x (10 + 4)
    assert sync["wire_bytes_per_cycle"]["total"] == (10 + 4 + 4 * 5) + (10 + 4 + 4) + 4 * 21
    # FF FF FD 00, FE, LEN (2), 0x55, then per servo error, id, 10 data bytes, CRC (2)
    assert fast["wire_bytes_per_cycle"]["total"] == (10 + 4 + 4 * 5) + (10 + 4 + 4) + 8 + 4 * 14
    assert fast["wire_bound_ms"] < sync["wire_bound_ms"]
    assert set(report["targets"]) == {"SYNC_READ", "FAST_SYNC_READ"}
    assert {"hardware", "python", "targets"} <= set(report)
