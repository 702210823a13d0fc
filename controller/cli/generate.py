"""`reactor generate --actor CLIP`: a reactor for an actor, written in the ReGenNet layout."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_MODEL = str(Path(__file__).resolve().parents[2] / "marrs" / "weights" / "nano")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("generate", help="generate a reactor for an actor clip with a MARRS model",
                       description="Read the actor of a clip (a ReGenNet-layout HDF5: actor channels "
                                   "0:3, or a .npy/.npz of shape [T, 56, 3] or [T, 56, 6]), generate the reactor, write "
                                   "both persons as one clip [T, 56, 6] to --out, and optionally a video.")
    p.add_argument("--actor", required=True, help="HDF5 file (ReGenNet layout) or .npy/.npz [T, 56, 3|6] (its actor)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--key", help="clip key in the HDF5 file")
    which.add_argument("--index", type=int, default=0, help="clip index in key order (default: 0)")
    p.add_argument("--model", default=DEFAULT_MODEL, help="checkpoint folder (default: the shipped nano)")
    p.add_argument("--mode", default="stream", choices=["stream", "causal", "offline"],
                   help="stream: the streaming reactor, frame by frame (default); causal: the same, "
                        "whole clip at once; offline: MAR's iterative random-order decoding")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--method", choices=["ddpm", "ddim"], default=None, help="diffusion sampler")
    p.add_argument("--steps", type=int, default=None, help="diffusion steps")
    p.add_argument("--temperature", type=float, default=None)
    p.add_argument("--iterations", type=int, default=None, help="offline MAR iterations")
    p.add_argument("--out", default=None, help="output .h5 (default: generated_KEY.h5)")
    p.add_argument("--video", default=None, help="also render an .mp4/.gif through `reactor view`")
    p.add_argument("--device", default="cpu")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from controller.model_stage import lag_frames
    from marrs.data.clips import ClipSkeletons, load_motion
    from marrs.data.regennet import Clip, write_clips
    from marrs.model import checkpoint
    from marrs.model.sampling import generate
    from marrs.model.streaming import StreamingReactor, stream_clip

    key, actor, _ = load_motion(args.actor, args.key, args.index)
    model, _ = checkpoint.load(args.model, device=args.device)
    if len(actor) <= lag_frames(model):
        print(f"generate: {args.actor}: {len(actor)} frame(s), fewer than the model's lookahead "
              f"({lag_frames(model) + 1} frames, one token): the reactor is completed by repeating the "
              f"last actor frame (`reactor run` refuses such a clip)", file=sys.stderr)
    over = dict(method=args.method, steps=args.steps, temperature=args.temperature)
    if args.mode == "stream":
        from tqdm import tqdm

        with tqdm(total=len(actor), desc="generate", unit="frame", mininterval=2.0) as bar:
            reactor = stream_clip(StreamingReactor(model, seed=args.seed, **over), actor, progress=bar.update)
    else:
        with torch.inference_mode():
            reactor = generate(model, actor, args.mode, seed=args.seed, iterations=args.iterations, **over)
    out = Path(args.out or f"generated_{key}.h5")
    clip = Clip(key, actor.astype(np.float32), reactor.astype(np.float32))
    write_clips(out, [clip], attrs={"model": str(args.model), "mode": args.mode, "seed": str(args.seed)})
    print(f"wrote {out} ({len(actor)} frames, {key}, model {model.cfg.name}, {args.mode})")
    if args.video:
        from sim.clip_video import render_clips

        render_clips([(clip, *ClipSkeletons(args.actor)(key))], Path(args.video))
        print(f"wrote {args.video}")
    return 0
