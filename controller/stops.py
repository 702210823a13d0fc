"""How a session ends, and the exit status of `reactor run` for each way.

Every stop other than the end of the input holds the last command and turns torque off on
every sink before the loop returns; the report and the recording's "end" line carry
`stopped_by` and `exit_status`.

    kind     stopped_by                                  exit status
    done     "end of stream", "time limit"               0
    sigterm  "signal SIGTERM" (a service manager's stop) 0
    sigint   "signal SIGINT" (Ctrl-C)                    130
    estop    "estop: <how>": SIGUSR1, the key, a packet  3
    fault    "fault: <cause>": a bus fault, the model    4
             worker dead, a thread of the session dead,
             the recording unwritable, an error in the loop
    fall     "fall: <sink>: <why> at <t> s": the free-    5
             root simulation fell (root under half its
             starting height or tilted past 60 deg)
    (none)   an error before the loop ran: a bad option,  2
             file or port (one line on stderr, no report)
"""

from __future__ import annotations

EXIT_STATUS = {"done": 0, "sigterm": 0, "sigint": 130, "estop": 3, "fault": 4, "fall": 5}
ERROR_STATUS = 2  # the command failed before a session ran (printed by the CLI)
KINDS = tuple(EXIT_STATUS)


def stopped_by(kind: str, reason: str) -> str:
    """The `stopped_by` text of a stop."""
    if kind in ("estop", "fault", "fall"):
        return f"{kind}: {reason}"
    return reason


def kind_of(stopped: str | None) -> str:
    """The kind of a `stopped_by` text (None, from a session that never stopped: fault)."""
    if stopped in ("end of stream", "time limit"):
        return "done"
    if stopped == "signal SIGTERM":
        return "sigterm"
    if stopped == "signal SIGINT":
        return "sigint"
    if stopped and stopped.startswith("estop: "):
        return "estop"
    if stopped and stopped.startswith("fall: "):
        return "fall"
    return "fault"


def exit_status(stopped: str | None) -> int:
    return EXIT_STATUS[kind_of(stopped)]


def help_text() -> str:
    """The table above, for `--help`."""
    return __doc__.split("\n\n", 2)[2].rstrip()
