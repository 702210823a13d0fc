"""`reactor eval`: the paper's evaluation protocol (Table 1 and Table 6 formats) on a
dataset in the ReGenNet layout, and `reactor eval train-evaluator` for the evaluator.

    reactor eval --quick                                  # a small slice, seconds to minutes
    reactor eval --rows real,nn,mirror                    # the full 20 x 1000 protocol
    reactor eval --rows real --model runs/nano/generator/best --model offline=runs/off/generator/best@offline
    reactor eval --rows none --model s10=marrs/weights/nano --model s3=marrs/weights/nano,steps=3,temperature=0.8
    reactor eval train-evaluator --data build/synth/xsub.train.h5 --out marrs/weights/evaluator
    reactor eval merge build/eval/references.json build/eval/nano.json --out docs/results_table
    reactor eval sessions --data build/synth/sessions.test.h5     # the shipped model streamed through sessions
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from controller.cli import eval_sessions
from controller.cli.eval_sessions import threads

DEFAULT_DATA = "build/synth/xsub.train.h5"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate models and references with the paper's protocol",
                       description="FID / accuracy / diversity / multimodality with the recognition "
                                   "evaluator, train- and test-conditioned, N samples x R repeats; APE/AVE "
                                   "and interaction success. Writes a markdown table (paper Table 1 format) "
                                   "and JSON.")
    p.add_argument("--data", default=DEFAULT_DATA, help=f"training HDF5 (default: {DEFAULT_DATA}); the test "
                   "file is found by 'train' -> 'test'")
    p.add_argument("--evaluator", default=None, help="evaluator checkpoint folder (default: the shipped one)")
    p.add_argument("--rows", default="real,nn,mirror",
                   help="comma-separated reference rows: real, nn, mirror, or none (default: real,nn,mirror)")
    p.add_argument("--model", action="append", default=[], metavar="[NAME=]PATH[@offline][,KEY=VALUE...]",
                   help="a MARRS checkpoint row (repeatable); @offline samples with MAR's offline loop; "
                        "KEY=VALUE overrides a sampling option of the checkpoint's config for this row "
                        "(steps, temperature, method, iterations, blend), e.g. nano-s3=marrs/weights/nano,steps=3")
    p.add_argument("--quick", action="store_true", help="64 samples x 2 repeats on the first 240 clips")
    p.add_argument("--samples", type=int, default=None, help="samples per repeat (default 1000)")
    p.add_argument("--repeats", type=int, default=None, help="repeats (default 20)")
    p.add_argument("--kinematic-repeats", type=int, default=None, help="repeats with APE/AVE and success (default 5)")
    p.add_argument("--limit", type=int, default=None, help="only the first LIMIT clips per split")
    p.add_argument("--splits", default="train,test", help="train,test (default) or one of them")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch", type=int, default=500, help="generation batch (default 500)")
    p.add_argument("--threads", type=int, default=None, help="torch threads")
    p.add_argument("--out", default="build/eval/results", help="output stem: STEM.md and STEM.json "
                   "(default: build/eval/results)")
    p.add_argument("--plots", default=None, help="folder for per-class PNG bar charts (default: none)")
    p.add_argument("--any-data", action="store_true", help="evaluate even if the data is not the data the "
                   "evaluator was trained on (its fingerprint differs)")
    p.set_defaults(func=run)
    st = p.add_subparsers(dest="eval_command", metavar="SUBCOMMAND")
    t = st.add_parser("train-evaluator", help="train the recognition evaluator on real pairs")
    t.add_argument("--data", default=DEFAULT_DATA, help=f"training HDF5 (default: {DEFAULT_DATA})")
    t.add_argument("--out", default="build/eval/evaluator", help="checkpoint folder (default: build/eval/evaluator)")
    t.add_argument("--epochs", type=int, default=8)
    t.add_argument("--batch", type=int, default=64)
    t.add_argument("--lr", type=float, default=2e-3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--limit", type=int, default=None, help="only the first LIMIT clips per split")
    t.add_argument("--threads", type=int, default=None, help="torch threads")
    t.set_defaults(func=run_train)
    eval_sessions.register(st)
    mg = st.add_parser("merge", help="one table from several `reactor eval` JSON files (same protocol)",
                       description="Rows evaluated in separate runs see the same draws when protocol, data "
                                   "and evaluator match (draws depend on the seed, split and repeat only; "
                                   "the evaluator is the same when its weights are, wherever its folder "
                                   "lies: their sha256 is recorded, or read from the folder); "
                                   "this joins them into one table.")
    mg.add_argument("json", nargs="+", help="results JSON files, rows kept in this order")
    mg.add_argument("--out", default="build/eval/merged", help="output stem (default: build/eval/merged)")
    mg.add_argument("--plots", default=None, help="folder for per-class PNG bar charts")
    mg.set_defaults(func=run_merge)


def run_train(args: argparse.Namespace) -> int:
    threads(args.threads)
    from marrs.eval.train import EvaluatorTraining, train_evaluator

    meta = train_evaluator(EvaluatorTraining(data=args.data, out=args.out, epochs=args.epochs, batch=args.batch,
                                             lr=args.lr, seed=args.seed, limit=args.limit))
    print(json.dumps(meta["real_accuracy"], indent=1))
    print(f"wrote {args.out}")
    return 0


def _write(results: dict, out: Path, plots: str | None) -> None:
    from marrs.eval import report

    out.parent.mkdir(parents=True, exist_ok=True)
    md = report.markdown(results)
    out.with_suffix(".md").write_text(md)
    out.with_suffix(".json").write_text(json.dumps(results, indent=1) + "\n")
    print(md)
    if plots:
        from marrs.eval.plot import result_plots

        for f in result_plots(results, plots):
            print(f"wrote {f}")
    print(f"wrote {out.with_suffix('.md')} and {out.with_suffix('.json')}")


def run_merge(args: argparse.Namespace) -> int:
    from marrs.eval.report import merge

    docs = [json.loads(Path(f).read_text()) for f in args.json]
    _write(merge(docs, [str(f) for f in args.json]), Path(args.out), args.plots)
    return 0


def run(args: argparse.Namespace) -> int:
    threads(args.threads)
    import dataclasses

    from marrs.eval import checkpoint, protocol
    from marrs.eval.clipset import ClipSet, fingerprint
    from marrs.eval.errors import EvalError
    from marrs.eval.methods import methods_for

    evaluator, emeta = checkpoint.load(args.evaluator or checkpoint.SHIPPED)

    want, have = emeta.get("data_fingerprint"), fingerprint(args.data)
    if want and want != have and not args.any_data:
        raise EvalError(f"{args.data} (fingerprint {have}) is not the data the evaluator was trained on "
                        f"({emeta.get('train_file', '?')}, fingerprint {want}); train one for this data with "
                        f"`reactor eval train-evaluator --data {args.data}`, or pass --any-data")
    p = protocol.QUICK if args.quick else protocol.Protocol()
    over = {k: v for k, v in (("samples", args.samples), ("repeats", args.repeats), ("limit", args.limit),
                              ("kinematic_repeats", args.kinematic_repeats)) if v is not None}
    splits = tuple(s.strip() for s in args.splits.split(","))
    if not set(splits) <= set(protocol.SPLITS):
        raise EvalError(f"--splits {args.splits!r}: splits are train, test")
    p = dataclasses.replace(p, seed=args.seed, splits=splits, **over)
    train = ClipSet.load(args.data, p.limit)
    methods = methods_for(args.rows, args.model, train, evaluator.cfg.window, args.batch)
    results = protocol.run(p, evaluator, args.data, methods)
    results["data"]["fingerprint"] = have
    where = args.evaluator or checkpoint.SHIPPED
    results["evaluator"].update({"checkpoint": str(where), "sha256": checkpoint.digest(where), "data_fingerprint": want,
                                 "real_test_accuracy": emeta.get("real_accuracy", {}).get("test", {}).get("accuracy")})
    _write(results, Path(args.out), args.plots)
    return 0
