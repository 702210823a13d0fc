"""A contact sheet of the model's streamed reactions, every class: to look at them.

    PYTHONPATH=. python scripts/streamed_classes.py build/synth/xsub.test.h5 \
        --per-class 2 --out docs/img/streamed_classes.png

For the first `--per-class` clips of each class of a ReGenNet file, the model (`--model`,
default the shipped weights at their own sampling setting) answers the clip's actor as the
controller streams it (`StreamingReactor`, one actor frame at a time, clip k at seed
`--seed` + k, no re-anchoring needed inside a clip). Each cell is the moment the real
reactor has moved furthest from its first pose: actor blue, the generated reactor red, the
recorded reactor grey, and the class check of the generated reaction (marrs.synth.checks:
pass / FAIL with its figure) over it. Prints one JSON line per clip.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")


def main() -> int:
    from PIL import Image
    from tqdm import tqdm

    from controller.model_stage import load_model
    from marrs.data.clips import ClipSkeletons
    from marrs.data.regennet import iter_clips
    from marrs.kinematics import forward_kinematics
    from marrs.model.streaming import StreamingReactor, stream_clip
    from marrs.synth.checks import check
    from sim.clip_video import furthest_move, generated_cell
    from sim.render import tile

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", help="ReGenNet HDF5 file with the synthetic manifest beside it (its classes' checks)")
    ap.add_argument("--model", default=None, help="causal checkpoint folder[,KEY=VALUE...] (default: the shipped nano)")
    ap.add_argument("--per-class", type=int, default=1, help="clips per class (default 1)")
    ap.add_argument("--seed", type=int, default=0, help="sampling seed (clip k uses seed + k)")
    ap.add_argument("--cell", type=int, nargs=2, default=(400, 300), metavar=("W", "H"))
    ap.add_argument("--out", default="streamed_classes.png", help="output PNG")
    args = ap.parse_args()

    model, info = load_model(args.model)
    if not info.trained:
        sys.exit(f"no trained model at {info.path}")
    skeletons = ClipSkeletons(Path(args.data))
    taken: dict[str, int] = {}
    keys = []
    for clip in iter_clips(args.data):
        cls = clip.key[-4:]
        if taken.get(cls, 0) < args.per_class:
            taken[cls] = taken.get(cls, 0) + 1
            keys.append(clip.key)
    keys.sort(key=lambda k: (k[-4:], k))
    cells = []
    for k, clip in enumerate(tqdm(list(iter_clips(args.data, keys)), desc="streaming", unit="clip")):
        ska, skr = skeletons(clip.key)
        action = skeletons.action(clip.key)
        if action is None:
            sys.exit(f"{args.data}: clip {clip.key} has no class name in its manifest (a synthetic file is needed)")
        gen = stream_clip(StreamingReactor(model, seed=args.seed + k), clip.actor)
        res = check(action, clip.actor, gen, ska, skr)
        print(json.dumps({"clip": clip.key, "action": action, "passed": bool(res.passed),
                          "figure": round(float(res.figure), 4)}))
        pa, pr, pg = (forward_kinematics(p, s).positions for p, s in
                      ((clip.actor, ska), (clip.reactor, skr), (gen, skr)))
        t = furthest_move(pr)
        verdict = "pass" if res.passed else "FAIL"
        cells.append(generated_cell(pa, pr, pg, t, f"{action} ({clip.key[-4:]})  t={t / 30:.1f} s  "
                                    f"{verdict} {res.figure:.2f}", *args.cell))
    Image.fromarray(tile(cells, 4)).save(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
