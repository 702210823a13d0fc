#!/usr/bin/env python3
"""The camera fit's validation set: where its settings (filters, the hand fit's weights)
are chosen, apart from the test clips (tests/test_mocap_fit.py: the demo clip's actor and
reactor) that give the reported figures.

Clips of the synthetic training split (build/synth/xsub.train.h5, `reactor generate`):
the first 4 of a seed-11 draw of its keys with at least 110 frames, actor and reactor,
110 frames each; landmarks in MediaPipe's topology on a 1.80 m subject, Gaussian noise
per axis and dropouts as the test's, noise seeds 5, 6, ... (the test's is 1). Prints,
per noise, the means over the 8 sequences: body and finger joints [cm] (about the
pelvis), fingers about their wrist, the wrists' place [cm] and turn [deg].

Usage: PYTHONPATH=. python scripts/fit_validation.py [--noise 0.01 0.02] [--data PATH]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from marrs.data.regennet import list_keys, read_clip
from marrs.kinematics import forward_kinematics
from marrs.mocap.fit import LandmarkFit
from marrs.mocap.landmarks import synthetic_landmarks
from marrs.rotations import geodesic_angle
from marrs.skeleton import BODY_JOINTS, JOINT_INDEX, LEFT_HAND, RIGHT_HAND, Skeleton


def validation_clips(path: str, n: int = 4, frames: int = 110, seed: int = 11) -> list[np.ndarray]:
    keys = list_keys(path)
    out: list[np.ndarray] = []
    for i in np.random.default_rng(seed).choice(len(keys), 40, replace=False):
        clip = read_clip(path, keys[i])
        if len(clip.actor) >= frames:
            out += [clip.actor[:frames].astype(float), clip.reactor[:frames].astype(float)]
        if len(out) >= 2 * n:
            return out
    raise SystemExit(f"{path}: fewer than {n} clips of {frames} frames among the draw")


def figures(poses: np.ndarray, truth: np.ndarray, sk: Skeleton) -> dict[str, float]:
    fa, fb = forward_kinematics(poses, sk), forward_kinematics(truth, sk)
    a = fa.positions - fa.positions[:, :1]
    b = fb.positions - fb.positions[:, :1]
    body = [j for j in BODY_JOINTS if j < 22]
    hands = list(LEFT_HAND + RIGHT_HAND)
    wrists = [JOINT_INDEX["left_wrist"], JOINT_INDEX["right_wrist"]]
    rel = [(a[:, list(h)] - a[:, [w]]) - (b[:, list(h)] - b[:, [w]]) for h, w in zip((LEFT_HAND, RIGHT_HAND), wrists,
                                                                                    strict=True)]
    return {"body_cm": 100 * np.linalg.norm(a[:, body] - b[:, body], axis=-1).mean(),
            "fingers_cm": 100 * np.linalg.norm(a[:, hands] - b[:, hands], axis=-1).mean(),
            "fingers_about_wrist_cm": 100 * np.linalg.norm(np.concatenate(rel, 1), axis=-1).mean(),
            "wrist_cm": 100 * np.linalg.norm(a[:, wrists] - b[:, wrists], axis=-1).mean(),
            "wrist_deg": np.degrees(geodesic_angle(fa.rotations[:, wrists], fb.rotations[:, wrists]).mean())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--noise", type=float, nargs="+", default=[0.01, 0.02], help="landmark noise [m] (default: 0.01 0.02)")
    p.add_argument("--data", default="build/synth/xsub.train.h5", help="the training split (default: %(default)s)")
    args = p.parse_args()
    sk = Skeleton.default(1.80)
    clips = validation_clips(args.data)
    for noise in args.noise:
        rows = []
        for i, pose in enumerate(clips):
            body, vis, hands = synthetic_landmarks(pose, sk, rng=np.random.default_rng(5 + i), noise=noise,
                                                   dropout=0.0005)
            fit = LandmarkFit()
            out = [fit.fit(t / 30, body[t], vis[t], (hands[t, 0], hands[t, 1])) for t in range(len(pose))]
            keep = [t for t, o in enumerate(out) if o is not None]
            rows.append(figures(np.array([out[t] for t in keep]), pose[keep], sk))
        print(json.dumps({"noise_m": noise, **{k: round(float(np.mean([r[k] for r in rows])), 3) for k in rows[0]}}))


if __name__ == "__main__":
    main()
