"""`reactor eval sessions`: the shipped (or a given causal) model streamed through whole
test sessions as the controller feeds it, judged per interaction (marrs/eval/sessions.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

DEFAULT_SESSIONS = "build/synth/sessions.test.h5"


def threads(n: int | None) -> None:
    """--threads: torch's thread count, where given."""
    if n:
        import torch

        torch.set_num_threads(n)


def register(st) -> None:
    """Add sessions to `reactor eval`'s subparsers."""
    se = st.add_parser("sessions", help="stream the model through whole test sessions and judge it",
                       description="The session benchmark: the model streams through every session of "
                                   "FILE frame by frame as the controller feeds it (re-anchoring on) and is "
                                   "judged per interaction (class check), on false reactions while the actor "
                                   "idles, reaction onset, root drift, token-boundary steps and jerk, and "
                                   "re-anchorings (docs/results.md). Writes OUT.json.")
    se.add_argument("--data", default=DEFAULT_SESSIONS,
                    help=f"sessions file (default: {DEFAULT_SESSIONS}; `reactor dataset synth --sessions N`)")
    se.add_argument("--model", default=None, metavar="PATH[,KEY=VALUE...]",
                    help="causal MARRS checkpoint folder (default: marrs/weights/nano); KEY=VALUE overrides "
                         "a sampling option of its config, e.g. marrs/weights/nano,steps=5,temperature=0.7")
    se.add_argument("--limit", type=int, default=None, help="only LIMIT sessions (after --skip)")
    se.add_argument("--skip", type=int, default=0, help="leave out the first SKIP sessions (to stream in parts)")
    se.add_argument("--judge", nargs="+", default=None, metavar="STREAMED",
                    help="stream nothing: judge sessions streamed earlier with --save (parts judged together, "
                         "one idle threshold over all)")
    se.add_argument("--placed", action="store_true",
                    help="start each stream from where the session's reactor stands at its first frame "
                         "(StreamingReactor's reactor_start: a robot knows its own place); default: the "
                         "model places its reactor itself")
    se.add_argument("--seed", type=int, default=0, help="sampling seed (session k uses seed + k)")
    se.add_argument("--threads", type=int, default=None, help="torch threads")
    se.add_argument("--save", default=None, help="also write the streamed sessions to this .h5 (to look at)")
    se.add_argument("--sheet", default=None, metavar="PNG",
                    help="also render a contact sheet of the first session: one frame per interaction "
                         "and aborted start and one idle frame; actor blue, generated reactor red, real grey")
    se.add_argument("--out", default="build/eval/sessions", help="output stem: OUT.json (default: build/eval/sessions)")
    se.set_defaults(func=run_sessions)


def run_sessions(args: argparse.Namespace) -> int:
    threads(args.threads)
    from controller.model_stage import SHIPPED
    from marrs.eval import sessions
    from marrs.eval.errors import EvalError
    from marrs.model import checkpoint
    from marrs.synth.sessions import iter_sessions, session_keys

    if args.limit is not None and args.limit < 1:
        raise EvalError(f"--limit {args.limit}: must be at least 1")
    keys = session_keys(args.data)  # a file without sessions fails here, before the model loads
    if not 0 <= args.skip < len(keys):
        raise EvalError(f"--skip {args.skip}: {args.data} has {len(keys)} sessions; give 0..{len(keys) - 1}")
    out = Path(args.out).with_suffix(".json")
    save = args.save or (str(out.with_suffix(".streamed.h5")) if args.sheet else None)
    if args.judge:
        res = sessions.judge(args.data, args.judge)
        save = args.judge[0]
    else:
        path = args.model or str(SHIPPED)
        model, _ = checkpoint.load_spec(path)
        if not model.cfg.generator.causal:
            raise EvalError(f"--model {path}: an offline model cannot stream; give a causal one")
        res = sessions.run(model, args.data, args.limit, args.seed, save=save, skip=args.skip,
                           placed=args.placed)
        res["model"] = path
        res["sampling"] = dict(model.cfg.sampling.__dict__)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res["summary"], indent=1))
    print(f"wrote {out}" + (f" and {save}" if save and not args.judge else ""))
    if args.sheet:
        import imageio.v2 as imageio

        from sim.clip_video import session_sheet

        gen = next(iter_sessions(save))
        real = next(iter_sessions(args.data, [gen.key]))
        imageio.imwrite(args.sheet, session_sheet(real, gen.reactor))
        print(f"wrote {args.sheet}")
    return 0
