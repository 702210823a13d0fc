"""`reactor bench soak`: the controller for a long time under hostile conditions, JSON.

Sessions of `reactor run` back to back (UDP stream of the demo clip at 30 Hz, the shipped
model in its worker, op3 on the `virtual` sink: the real SDK and driver on the virtual
chain backed by MuJoCo), with hostile datagrams throughout, bus reply faults on a seeded
schedule, and each session ending by its time limit, an e-stop packet, a killed model
worker or a servo hardware error. Prints the totals that must all be 0: crashes (or a
session ending other than scheduled), silent thread deaths, goals outside limits,
rate-limit breaches at the wire, lost recording frames, torque left on; and sessions
started / not started (each with its reason) and commands per started session. Exit 0
when every total is 0 and at least half the sessions started. See controller/soak.py.
"""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("soak", help="long run under fuzz traffic, bus faults and worker kills (JSON)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=30.0, help="how long to soak (default 30)")
    p.add_argument("--session-seconds", type=float, default=90.0, help="longest session (default 90)")
    p.add_argument("--fuzz-hz", type=float, default=50.0, help="hostile datagrams per second (default 50)")
    p.add_argument("--seed", type=int, default=0, help="schedule and fuzz seed (default 0)")
    p.add_argument("--workdir", help="where the session recordings go while checked (default: a temp folder)")
    p.add_argument("--out", help="also write the JSON here")
    p.set_defaults(func=run)


def run(args) -> int:
    from controller.soak import soak

    def progress(k, entry, totals):
        ended = entry.get("stopped_by") or f"did not start: {entry.get('start_failure') or entry.get('crash')}"
        print(f"soak: session {k}: {entry['ending']} -> {ended} "
              f"({entry.get('seconds')} s, {entry.get('commands')} commands); totals {totals}",
              file=sys.stderr, flush=True)

    report = soak(args.minutes, args.session_seconds, args.seed, args.fuzz_hz, args.workdir, progress)
    text = json.dumps(report, indent=1, default=float)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0 if report["passed"] else 1
