"""`reactor train vae|generator|all`: train MARRS's two stages (see marrs/train/__init__.py
for the torchrun commands)."""

from __future__ import annotations

import argparse
import json

DEFAULT_DATA = "build/synth/xsub.train.h5"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", default=DEFAULT_DATA, help=f"training HDF5 (default: {DEFAULT_DATA}); "
                   "feature_stats.npz must sit beside it, the test file is found by 'train' -> 'test'")
    p.add_argument("--out", default="runs/nano", help="run folder (default: runs/nano)")
    p.add_argument("--size", default="nano", help="model size: nano, tiny, small, base (default: nano)")
    p.add_argument("--lr", type=float, default=2e-4, help="peak learning rate (default: 2e-4)")
    p.add_argument("--warmup", type=int, default=1000, help="linear warm-up steps (default: 1000)")
    p.add_argument("--ema", type=float, default=0.999, help="EMA decay per step (default: 0.999)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=None, help="torch threads per process")
    p.add_argument("--workers", type=int, default=0, help="DataLoader workers (default: 0)")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda (default: auto)")
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--val-every", type=int, default=200)
    p.add_argument("--ckpt-every", type=int, default=200)
    p.add_argument("--aum", default=None, help="AUM ablation: both, none, body_to_hands, hands_to_body")
    p.add_argument("--offline", action="store_true", help="train the offline (bidirectional) model")
    p.add_argument("--head", default=None, choices=("diffusion", "l2"),
                   help="ablation: 'l2' regresses tokens with an L2 loss instead of the diffusion head")
    p.add_argument("--fuse", default=None, choices=("acf", "concat"),
                   help="ablation: 'concat' = ReGenNet's concatenate fuse instead of ACF")
    p.add_argument("--condition", default=None, choices=("same", "past"),
                   help="generator: which actor tokens condition reactor token t: 'same' (<= t, the "
                        "paper's online model, default) or 'past' (< t: anticipation; the controller "
                        "then commands reactor frame k once actor frame k is in)")
    p.add_argument("--units", default=None, choices=("body_hands", "whole"),
                   help="ablation: 'whole' = one whole-body unit (no unit division); give it to "
                        "both stages (the VAE changes too)")
    p.add_argument("--pos-weight", type=float, default=None,
                   help="VAE stage: weight of the joint-position loss (default: the size's, 0.05; "
                        "0 turns it off)")
    p.add_argument("--sessions", action="append", default=[], metavar="FILE",
                   help="also train on the windows of these long recordings (repeatable; e.g. "
                        "build/synth/sessions.train.h5 from `reactor dataset synth --sessions N`): "
                        "each contributes windows in proportion to its length, normalised with the "
                        "clips' statistics")
    p.add_argument("--session-share", type=float, default=None, metavar="F",
                   help="with --sessions: the fraction of each epoch's windows that come from the "
                        "sessions, 0 < F < 1 (default: as many as fit end to end, length // window)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/<stage>/last exactly")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the UD-VAE, the generator, or both",
                       description="Train MARRS: stage 1 the UD-VAE, stage 2 the masked autoregressive "
                                   "generator on its tokens. Checkpoints: OUT/<stage>/{last,best}; logs: "
                                   "OUT/<stage>/log.jsonl. Runs under torchrun unchanged.")
    st = p.add_subparsers(dest="stage", metavar="STAGE")
    st.required = True
    for name, helptext, steps, batch in (("vae", "stage 1: the UD-VAE", 3000, 64),
                                         ("generator", "stage 2: the generator", 6000, 64)):
        s = st.add_parser(name, help=helptext)
        _common(s)
        s.add_argument("--steps", type=int, default=steps, help=f"steps (default: {steps})")
        s.add_argument("--batch", type=int, default=batch, help=f"batch per process (default: {batch})")
        if name == "generator":
            s.add_argument("--vae", default=None, metavar="CKPT",
                           help="the UD-VAE to train on: a VAE checkpoint folder, or shipped weights "
                                "(e.g. marrs/weights/nano: their UD-VAE is kept) (default: OUT/vae/best, "
                                "or --init's)")
            s.add_argument("--init", default=None, metavar="CKPT",
                           help="fine-tune: start from this trained generator (weights and latent "
                                "statistics; e.g. marrs/weights/nano) instead of a fresh one; its UD-VAE "
                                "is used unless --vae gives the same one")
        s.set_defaults(func=run)
    a = st.add_parser("all", help="both stages, one after the other")
    _common(a)
    a.add_argument("--vae-steps", type=int, default=3000)
    a.add_argument("--generator-steps", type=int, default=6000)
    a.add_argument("--vae-batch", type=int, default=64)
    a.add_argument("--vae-lr", type=float, default=None, help="the VAE stage's peak learning rate "
                   "(default: --lr)")
    a.add_argument("--generator-batch", type=int, default=64)
    a.set_defaults(func=run)
    sh = st.add_parser("ship", help="package a finished run as shipped weights with a model card")
    sh.add_argument("--run", default="runs/nano", help="run folder (default: runs/nano)")
    sh.add_argument("--out", default="marrs/weights/nano", help="target folder (default: marrs/weights/nano)")
    sh.add_argument("--command", default="", help="the training command, for the card")
    sh.set_defaults(func=_ship)


def _ship(args: argparse.Namespace) -> int:
    from marrs.train.ship import ship

    out = ship(args.run, args.out, args.command)
    print(f"wrote {out}/model.safetensors, config.json, MODEL_CARD.md")
    return 0


def _config(args: argparse.Namespace, steps: int, batch: int):
    from marrs.model.config import model_config
    from marrs.train.config import TrainConfig

    model_config(args.size)  # unknown sizes fail here, listing the known ones
    if args.session_share is not None and not args.sessions:
        raise SystemExit("reactor train: --session-share needs --sessions FILE")
    return TrainConfig(data=args.data, out=args.out, size=args.size, steps=steps, batch=batch,
                       lr=args.lr, warmup=args.warmup, ema=args.ema, seed=args.seed,
                       threads=args.threads, workers=args.workers, device=args.device,
                       log_every=args.log_every, val_every=args.val_every,
                       ckpt_every=args.ckpt_every, aum=args.aum,
                       causal=False if args.offline else None, head=args.head, fuse=args.fuse,
                       condition=args.condition, units=args.units, pos_weight=args.pos_weight,
                       sessions=tuple(args.sessions), session_share=args.session_share,
                       vae=getattr(args, "vae", None), init=getattr(args, "init", None))


def run(args: argparse.Namespace) -> int:
    if args.stage == "all":
        from marrs.train.both import train_all

        out = train_all(_config(args, args.vae_steps, args.vae_batch).replace(lr=args.vae_lr or args.lr),
                        _config(args, args.generator_steps, args.generator_batch), args.resume)
    elif args.stage == "vae":
        from marrs.train.vae import train_vae

        out = train_vae(_config(args, args.steps, args.batch), args.resume)
    else:
        from marrs.train.generator import train_generator

        out = train_generator(_config(args, args.steps, args.batch), args.resume)
    import os

    if os.environ.get("RANK", "0") == "0":
        print(json.dumps(out, indent=2, default=str))
    return 0
