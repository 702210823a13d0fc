"""The house's layout: imports point down the flow only, and the bus driver runs without sim/."""

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# package -> the project packages it may import (DESIGN.md: data flows one way;
# dynamixel is the Dynamixel knowledge that the driver and the emulator share).
ALLOWED = {
    "marrs": set(),
    "dynamixel": {"marrs"},
    "retarget": {"marrs", "dynamixel"},
    "sim": {"marrs", "dynamixel", "retarget"},
    "controller": {"marrs", "dynamixel", "retarget", "sim"},
}


def _imports(path: Path) -> set[str]:
    """Top-level package names a file imports, anywhere in it (function bodies included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


def test_imports_point_down_the_flow_only():
    bad = []
    for package, allowed in ALLOWED.items():
        for path in sorted((ROOT / package).rglob("*.py")):
            wrong = (_imports(path) & set(ALLOWED)) - allowed - {package}
            if wrong:
                bad.append(f"{path.relative_to(ROOT)} imports {sorted(wrong)}")
    assert not bad, "imports against the flow:\n" + "\n".join(bad)


def test_dynamixel_reads_only_the_error_root_of_marrs():
    for path in sorted((ROOT / "dynamixel").rglob("*.py")):
        tree = ast.parse(path.read_text())
        modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert {m for m in modules if m.split(".")[0] == "marrs"} <= {"marrs.errors"}, path


def test_only_the_command_line_imports_the_command_line():
    # controller/cli/ is parse -> call -> print over the packages; nothing calls back into it
    bad = [str(p.relative_to(ROOT)) for package in ALLOWED for p in (ROOT / package).rglob("*.py")
           if "cli" not in p.relative_to(ROOT).parts[:2] and any(
               m == "controller.cli" or m.startswith("controller.cli.") for m in _modules(p))]
    assert not bad, f"modules importing controller.cli: {bad}"


def test_the_loop_and_the_session_probe_no_stage():
    # the stages' members are declared (controller/stages.py): no getattr/hasattr on them
    for name in ("loop.py", "session.py", "session_options.py", "stages.py"):
        tree = ast.parse((ROOT / "controller" / name).read_text())
        probes = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
                  and n.func.id in ("getattr", "hasattr")]
        assert not probes, f"controller/{name} probes members at lines {probes}"


def test_commands_stay_thin():
    # a command module parses, calls a package and prints: over 200 lines, logic has crept in
    long = {str(p.relative_to(ROOT)): n for p in sorted((ROOT / "controller" / "cli").glob("*.py"))
            if (n := len(p.read_text().splitlines())) > 200}
    assert not long, f"command modules over 200 lines (move the logic to its package): {long}"


def _modules(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
    return out


def test_the_bus_driver_never_imports_sim():
    # the bench starts the virtual chain as a process (python -m sim.dxl), and the driver
    # wired to an in-process chain lives outside (controller/virtual_robot.py)
    bad = [p.name for p in (ROOT / "controller" / "bus").glob("*.py") if "sim" in _imports(p)]
    assert not bad, f"controller/bus/ files importing sim: {bad}"


# Runs in a process where `import sim` fails, as on a robot's own computer without
# the simulator: the driver must import, scan, check models and read state.
_WITHOUT_SIM = textwrap.dedent("""
    import importlib.abc, json, sys

    class NoSim(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "sim" or name.startswith("sim."):
                raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
            return None

    sys.meta_path.insert(0, NoSim())
    port = sys.argv[1]

    from controller.bus import DynamixelBus
    from controller.bus.driver import scan_port
    from controller.cli import main
    from dynamixel import ServoRecord, ServoTable

    found = scan_port(port, 2_000_000, None)  # the SDK's 16 ms latency timer: room on a busy machine
    table = ServoTable(ServoRecord(f"j{i}", i, "XM430-W350", 1, 0.0, -1.0, 1.0) for i in (1, 2, 3))
    with DynamixelBus(port, 2_000_000, table) as bus:
        models = bus.check_models()
        state = bus.read_state()
    status = main(["bus", "scan", "--port", port, "--ids", "1-4"])
    print(json.dumps({"found": found, "models": models, "position": state.position.tolist(),
                      "scan_status": status,
                      "sim_loaded": sorted(m for m in sys.modules if m == "sim" or m.startswith("sim."))}))
""")


@pytest.fixture
def chain_process():
    """A virtual chain (ids 1-3) in its own process: the emulator lives in sim/."""
    proc = subprocess.Popen([sys.executable, "-m", "sim.dxl", "--ids", "1-3", "--no-wire-timing", "--watch-stdin"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("port "), (line, proc.stderr.read() if proc.poll() is not None else "")
    yield line.split()[1]
    proc.stdin.close()  # --watch-stdin: closing stdin stops it
    assert proc.wait(timeout=10) == 0


def test_the_driver_scans_and_reads_with_sim_unimportable(chain_process):
    import json

    run = subprocess.run([sys.executable, "-c", _WITHOUT_SIM, chain_process],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    report = json.loads(lines[-1])
    assert report["sim_loaded"] == []
    assert report["found"] == {"1": 1020, "2": 1020, "3": 1020}
    assert report["models"] == {"1": 1020, "2": 1020, "3": 1020}
    assert len(report["position"]) == 3
    assert report["scan_status"] == 0 and any("3 servo(s)" in x for x in lines)


def test_the_blocker_really_blocks_sim():
    # the test above is only worth something if the blocker stops `import sim` there
    code = _WITHOUT_SIM.split("port = sys.argv[1]")[0] + "\nimport sim.dxl\n"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode != 0 and "blocked by the test" in run.stderr
