"""`reactor bus emulate | bench`: the virtual servo chain on a pseudo-terminal, and the
driver's sustained control rate against it (the subcommands of `reactor bus` that need
the simulator's emulator, sim/dxl)."""

from __future__ import annotations

DEFAULT_BAUD = 2_000_000


def register(sub) -> None:
    """Add emulate and bench to `reactor bus`'s subparsers."""
    p = sub.add_parser("emulate", help="run a virtual servo chain on a pty until stopped",
                       description="Start virtual XM430-W350 servos with the robot's ids on a pseudo-terminal, "
                                   "print 'port <path>' and serve until Ctrl-C. Point scan, monitor or your own "
                                   "code at that path.")
    p.add_argument("--robot", default="op3", help="robot whose servo ids to emulate (default op3)")
    p.add_argument("--ids", default=None, help="emulate these ids instead, e.g. '1-20'")
    try:
        from sim.dxl.__main__ import add_chain_arguments  # the emulator's own options, defined once
    except ImportError:  # a robot's own computer without sim/: the driver's commands still work
        p.set_defaults(func=_no_emulator)
    else:
        add_chain_arguments(p, DEFAULT_BAUD)
        p.set_defaults(func=_emulate)

    p = sub.add_parser("bench", help="measure the sustained control rate against the virtual chain (JSON)",
                       description="Sync write of 20 goal positions + sync read back, through the driver, "
                                   "against the virtual chain in a child process with wire timing; prints JSON "
                                   "with rates, cycle times and the wire-time bound.")
    p.add_argument("--bauds", default="1000000,2000000", help="comma-separated baud rates (default 1000000,2000000)")
    p.add_argument("--servos", type=int, default=20, help="servos on the chain (default 20, an OP3)")
    p.add_argument("--seconds", type=float, default=1.0, help="length of each run [s] (default 1)")
    p.add_argument("--runs", type=int, default=5, help="runs per baud rate (default 5)")
    p.add_argument("--return-delay", type=int, default=1, help="Return Delay Time, 2 us units (default 1, as OP3)")
    p.add_argument("--latency-ms", type=float, default=5.0,
                   help="latency timer the reply timeouts assume [ms] (default 5: about 12 ms per reply, "
                        "so a busy shared CPU does not trip it; the SDK's own is 16)")
    p.add_argument("--out", default=None, help="also write the JSON to this file")
    p.set_defaults(func=_bench)


def _emulate(a) -> int:
    from dynamixel.protocol import ids_from_text
    from sim.dxl.__main__ import serve

    if a.ids:
        ids = ids_from_text(a.ids)
    else:
        from retarget.robots import load_servo_table

        ids = list(load_servo_table(a.robot).ids)
    try:
        return serve(ids, a.baud, not a.no_wire_timing, a.return_delay, a.fault, batch_s=a.batch_us * 1e-6)
    except KeyboardInterrupt:
        return 0


def _no_emulator(a) -> int:
    from controller.errors import ControllerError

    raise ControllerError("the virtual chain needs the simulator package (sim/), which is not importable here")


def _bench(a) -> int:
    from controller.bus.bench import run_bench
    from controller.cli.report import print_json

    bauds = tuple(int(b) for b in a.bauds.split(",") if b.strip())
    report = run_bench(bauds, a.servos, a.seconds, a.runs, a.return_delay, a.latency_ms)
    print_json(report, a.out)
    return 0
