"""`reactor bus ...`: scan a port, monitor, reboot and calibrate a robot (the driver's
commands, here); emulate one and benchmark the driver against it (cli/bus_virtual.py)."""

from __future__ import annotations

import json
import sys

from controller.cli import bus_virtual
from controller.cli.bus_virtual import DEFAULT_BAUD


def register(subparsers) -> None:
    bus = subparsers.add_parser(
        "bus",
        help="Dynamixel servo bus: scan, monitor, reboot, calibrate, emulate, bench",
        description="Talk to a Dynamixel Protocol 2.0 bus through dynamixel-sdk, or run a virtual "
                    "chain of XM430-W350 servos on a pseudo-terminal that behaves like one.",
    )
    sub = bus.add_subparsers(dest="bus_command", metavar="ACTION")
    sub.required = True

    p = sub.add_parser("scan", help="list the servos that answer on a port",
                       description="Ping the bus (one broadcast ping, or each id given) and list id and model.")
    _port_args(p)
    p.add_argument("--ids", default=None,
                   help="ping these ids one by one, e.g. '1-20' or '1,3,7' (default: one broadcast ping, ~0.8 s)")
    p.add_argument("--robot", default=None, help="name the joints of this robot's servo table (e.g. op3)")
    p.set_defaults(func=_scan)

    p = sub.add_parser("monitor", help="print a robot's joint state (read-only, torque untouched)",
                       description="Check every servo of the robot's table (id and model), then print present "
                                   "position [deg], velocity [deg/s], current [A] and hardware error status. "
                                   "Never writes: nothing moves.")
    _port_args(p)
    p.add_argument("--robot", default="op3", help="robot whose servo table to use (default op3)")
    p.add_argument("--rate", type=float, default=5.0, help="readings per second (default 5)")
    p.add_argument("--count", type=int, default=0, help="stop after this many readings (default 0: until Ctrl-C)")
    p.add_argument("--json", action="store_true", help="one JSON object per reading instead of a table")
    p.set_defaults(func=_monitor)

    p = sub.add_parser("reboot", help="reboot servos with a hardware error (torque stays off)",
                       description="Read every servo's Hardware Error Status and reboot those with one set "
                                   "(or the --ids given), wait for them to answer again and restore their "
                                   "settings. Torque stays off. Fix the cause (overload, heat, voltage) first.")
    _port_args(p)
    p.add_argument("--robot", default="op3", help="robot whose servo table to use (default op3)")
    p.add_argument("--ids", default=None, help="reboot these ids whatever their status, e.g. '3' or '1-20'")
    p.set_defaults(func=_reboot)

    p = sub.add_parser("calibrate", help="measure and store the robot's zero offsets (read-only)",
                       description="Hold the robot in its zero pose (every joint at 0 rad, as the robot's "
                                   "model defines it) with torque off, then run this: it reads every servo, "
                                   "computes the zero offset that makes its present reading 0 rad and stores "
                                   "the offsets per robot outside the repository (--out, else "
                                   "$REACTOR_CONFIG_DIR or ~/.config/reactor, calibration/<robot>.json). "
                                   "`reactor run --sink dynamixel` uses them from then on. Nothing is written "
                                   "to the servos.")
    _port_args(p)
    p.add_argument("--robot", default="op3", help="robot whose servo table to use (default op3)")
    p.add_argument("--readings", type=int, default=10, help="reads to average (default 10)")
    p.add_argument("--out", default=None, help="write the calibration here instead")
    p.set_defaults(func=_calibrate)

    bus_virtual.register(sub)


def _port_args(p) -> None:
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0 or a pty from 'emulate'")
    p.add_argument("--baud", type=int, default=DEFAULT_BAUD, help=f"baud rate (default {DEFAULT_BAUD})")
    p.add_argument("--latency-ms", type=float, default=16.0,
                   help="the adapter's USB latency timer [ms], sets reply timeouts (default 16, the SDK's)")


def _scan(a) -> int:
    from controller.bus.driver import scan_port
    from dynamixel.control_table import known_models
    from dynamixel.protocol import ids_from_text

    ids = ids_from_text(a.ids) if a.ids else None
    found = scan_port(a.port, a.baud, ids, a.latency_ms)
    names = {v: k for k, v in known_models().items()}
    joints = {}
    if a.robot:
        from retarget.robots import load_servo_table

        joints = {r.id: r.joint for r in load_servo_table(a.robot)}
    print(f"{len(found)} servo(s) on {a.port} at {a.baud} baud")
    for i, model in found.items():
        print(f"  id {i:3d}  model {model:5d} {names.get(model, '(unknown model)'):12s} {joints.get(i, '')}")
    return 0 if found else 1


def _monitor(a) -> int:
    import numpy as np

    from controller.bus.driver import DynamixelBus
    from controller.bus.monitor import readings
    from retarget.robots import load_servo_table

    table = load_servo_table(a.robot)
    with DynamixelBus(a.port, a.baud, table, latency_ms=a.latency_ms) as bus:  # read-only: no torque writes
        bus.check_models()
        for k, (s, hw) in enumerate(readings(bus, a.rate, a.count)):
            if a.json:
                print(json.dumps({"t": round(s.stamp, 4), "joints": list(table.joints),
                                  "position_rad": np.round(s.position, 4).tolist(),
                                  "velocity_rad_s": np.round(s.velocity, 4).tolist(),
                                  "current_a": np.round(s.current, 4).tolist(),
                                  "hardware_error": [hw[i] for i in table.ids]}), flush=True)
                continue
            print(f"-- reading {k + 1} ({len(table)} servos)")
            for j, r in enumerate(table):
                print(f"  {r.id:3d} {r.joint:14s} {np.degrees(s.position[j]):8.2f} deg "
                      f"{np.degrees(s.velocity[j]):8.2f} deg/s {s.current[j]:6.3f} A  hw={hw[r.id]:#04x}")
            sys.stdout.flush()
    return 0


def _reboot(a) -> int:
    from controller.bus.driver import DynamixelBus
    from dynamixel.protocol import ids_from_text
    from retarget.robots import load_servo_table

    table = load_servo_table(a.robot)
    with DynamixelBus(a.port, a.baud, table, latency_ms=a.latency_ms) as bus:
        bus.check_models()
        done = bus.reboot_faulted(ids=ids_from_text(a.ids) if a.ids else None)
        errors = bus.read_hardware_errors()
    print(f"rebooted {len(done)} servo(s): {', '.join(table.label(i) for i in done) or 'none had an error'}")
    left = [table.label(i) for i, b in errors.items() if b]
    if left:
        print(f"still faulted: {', '.join(left)}", file=sys.stderr)
        return 1
    return 0


def _calibrate(a) -> int:
    from pathlib import Path

    from controller.bus import calibration
    from controller.bus.driver import DynamixelBus
    from retarget.robots import load_servo_table

    table = load_servo_table(a.robot)
    with DynamixelBus(a.port, a.baud, table, latency_ms=a.latency_ms) as bus:  # read-only
        bus.check_models()
        offsets = calibration.measure(bus, a.readings)
    path = calibration.save(a.robot, offsets, a.port, Path(a.out) if a.out else None)
    for r in table:
        print(f"  {r.id:3d} {r.joint:14s} zero offset {r.zero_offset:+.4f} -> {offsets[r.joint]:+.4f} rad")
    print(f"wrote {path}")
    return 0
