"""The `reactor` console script: one entry point, a subcommand per job.

Each command group lives in its own module here and exposes
``register(subparsers)``; heavy imports happen inside the handlers so that
``reactor --help`` stays instant.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Command-group modules, in the order `reactor --help` lists them.
GROUPS = [
    "controller.cli.dataset",
    "controller.cli.view",
    "controller.cli.demo",
    "controller.cli.bus",
    "controller.cli.retarget",
    "controller.cli.bench",
    "controller.cli.train",
    "controller.cli.generate",
    "controller.cli.eval",
    "controller.cli.run",
    "controller.cli.send",
    "controller.cli.capture",
    "controller.cli.replay",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reactor",
        description=(
            "Real-time humanoid reaction controller: an online MARRS model generates a "
            "reactor's whole-body reaction to a streamed actor, retargeted onto a humanoid "
            "and sent to a MuJoCo simulation or a Dynamixel servo bus."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in GROUPS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    # The one place the GL backend is chosen: MuJoCo reads MUJOCO_GL when first imported,
    # and every command renders offscreen, headless (EGL) unless the user says otherwise.
    os.environ.setdefault("MUJOCO_GL", "egl")
    from marrs.errors import ReactorError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ReactorError as e:
        print(f"reactor {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"reactor {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
