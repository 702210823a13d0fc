"""Offline (whole-clip) smoothing: a smoothness-regularised solve over the joint trajectory.

The causal filter (`filtering.py`) is what a stream can have: it sees only the past, so
every rad/s^2 it removes from clean motion costs lag, and lag costs keypoint error. A
clip that is retargeted as a whole has no such limit. Given the per-frame IK solution
q_ik (T, n) and the scaled human targets, `smooth_trajectory` solves, once, the
linearised least-squares problem over the whole trajectory

    min_dq  sum_t  sum_f w_f |p_f(q_t) - target_f,t|^2 + r_f |J^r_f dq_t|^2   (keypoints)
          + mu sum_t |dq_t|^2                                      (stay near the IK)
          + lam sum_t |q_{t-1} - 2 q_t + q_{t+1}|^2               (joint acceleration)

with q = q_ik + dq, p_f linearised by its Jacobian at q_ik, w_f / r_f the body map's
position / rotation weights. The data term is in task space: joint motion that moves no
keypoint (an arm's twist about itself, a redundant spine) is smoothed almost freely,
motion that does is kept. It is zero-phase (no lag), and its data term is the targets,
not q_ik: it can end closer to them than the one-QP-per-frame IK. Unknowns are the
actuated joints and the root translation (its rotation stays as the IK had it). Fingers
move no keypoint; they get a plain second-order smoother with the body map's cutoff.
The system is banded (5 frame-blocks wide) and sparse: 0.4 (OP3) to 0.7 ms (humanoid) CPU
per frame, 1.9 ms with the humanoid's collision passes (docs/retarget.md).

The joint ranges are applied after the solve by clipping: every output is inside them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from retarget.errors import RetargetError

if TYPE_CHECKING:
    from retarget.robots import Robot

REFERENCE_FPS = 30.0  # `weight` is stated at this frame rate


@dataclass(frozen=True)
class SmootherConfig:
    weight: float = 5.0  # lam: acceleration cost [per (rad/frame^2)^2 at 30 fps]
    anchor: float = 0.01  # mu: cost of leaving the IK solution [per rad^2]
    finger_cutoff: float = 3.0  # [Hz] where the finger smoother halves an oscillation
    track_targets: bool = True  # data term: the targets (IK) or the input's own frames


def _jacobians(robot: Robot, qpos: np.ndarray, cols: np.ndarray):
    """Per frame, over the dof columns `cols`: H_t = sum_f w_f Jp^T Jp + r_f Jr^T Jr
    (T, k, k), the frames' positions (T, F, 3), their position Jacobians (T, F, 3, k) and
    the position weights w_f (F,)."""
    m = robot.model
    d = mujoco.MjData(m)
    frames = robot.body_map.frames
    ids = [(m.body(f.frame).id if f.type == "body" else m.site(f.frame).id, f.type)
           for f in frames]
    wp = np.array([f.position_weight for f in frames])
    wr = np.array([f.rotation_weight for f in frames])
    T, k = len(qpos), len(cols)
    H = np.zeros((T, k, k))
    P = np.zeros((T, len(frames), 3))
    Jp = np.zeros((T, len(frames), 3, k))
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for t in range(T):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for i, (obj, kind) in enumerate(ids):
            if kind == "body":
                mujoco.mj_jacBody(m, d, jp, jr, obj)
                P[t, i] = d.xpos[obj]
            else:
                mujoco.mj_jacSite(m, d, jp, jr, obj)
                P[t, i] = d.site_xpos[obj]
            a, b = jp[:, cols], jr[:, cols]
            Jp[t, i] = a
            H[t] += wp[i] * (a.T @ a) + wr[i] * (b.T @ b)
    return H, P, Jp, wp


def _gaps(robot: Robot, qpos: np.ndarray, pairs, min_distance: float, cols: np.ndarray):
    """[(t, gradient (k,), distance)] for every frame and geom pair closer than
    `min_distance`: the distance and its gradient over the dof columns `cols`."""
    m = robot.model
    d = mujoco.MjData(m)
    out = []
    fromto = np.zeros(6)
    j1, j2 = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    body = m.geom_bodyid
    for t, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        comp = False
        for g1, g2 in pairs:
            dist = mujoco.mj_geomDistance(m, d, g1, g2, min_distance, fromto)
            if dist >= min_distance:
                continue
            n = fromto[3:] - fromto[:3]
            norm = np.linalg.norm(n)
            if norm < 1e-9:
                continue
            if not comp:
                mujoco.mj_comPos(m, d)
                comp = True
            mujoco.mj_jac(m, d, j1, None, fromto[:3], body[g1])
            mujoco.mj_jac(m, d, j2, None, fromto[3:], body[g2])
            row = (n / norm) @ (j2 - j1)[:, cols]
            # Apart, the distance grows along the from->to normal; in contact (negative
            # distance) the two witness points have crossed and the sign flips.
            out.append((t, row if dist >= 0 else -row, dist))
    return out


def smooth_trajectory(robot: Robot, traj, config: SmootherConfig | None = None,
                      collisions: tuple[list, float] | None = None):
    """The smoothed trajectory (a `Trajectory` like `traj`); joints clipped to the ranges.

    `collisions`: (geom id pairs, minimum distance [m]): keep those pairs at least that
    far apart where the smoothing would bring them closer (a penalty on the linearised
    distance, re-solved up to COLLISION_PASSES times with the pairs found so far): the
    IK's collision avoidance is not undone by the smoothing.
    """
    c = config or SmootherConfig()
    if c.weight < 0 or c.anchor <= 0 or c.finger_cutoff <= 0:
        raise RetargetError(f"smoother needs weight >= 0, anchor > 0 and finger_cutoff > 0 "
                            f"Hz; got {c}")
    T, n = traj.q.shape
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    if T < 3 or c.weight == 0:
        return traj._replace(q=np.clip(traj.q, lo, hi))
    lam = c.weight * (REFERENCE_FPS / traj.fps) ** 4  # the same cost in rad/s^2 at any rate
    # Unknowns per frame: root translation (the free joint's world-frame dofs 0..2), joints.
    cols = np.concatenate([[0, 1, 2], np.asarray(robot.dof_index)])
    k = len(cols)
    x0 = np.concatenate([traj.root_pos, traj.q], axis=1)  # (T, k)
    H, P, Jp, wp = _jacobians(robot, traj.qpos(robot), cols)
    anchor = np.full(k, c.anchor)
    fingers = [3 + robot.joint_index(f.joint) for f in robot.body_map.fingers]
    if fingers:
        # A frequency response 1 / (1 + lam/mu w^4): one half at the cutoff.
        w = 2 * np.pi * c.finger_cutoff / traj.fps
        anchor[fingers] = lam * w**4
    H += anchor[None, :, None] * np.eye(k)[None]
    D = sp.diags([np.ones(T - 2), -2 * np.ones(T - 2), np.ones(T - 2)], [0, 1, 2],
                 shape=(T - 2, T))
    L = sp.kron(D.T @ D, sp.identity(k)) * lam
    A = (sp.block_diag(list(H)) + L).tocsr()
    b = -(L @ x0.reshape(-1))
    if c.track_targets:
        r = P - traj.targets  # (T, F, 3): where the IK left each frame, against its target
        b -= np.einsum("f,tfjk,tfj->tk", wp, Jp, r).reshape(-1)
    out = _solve(A, b, x0, traj, lo, hi)
    if collisions is None or not len(collisions[0]):
        return out
    pairs, min_distance = collisions
    rows, rhs = [], np.zeros(T * k)
    for _ in range(COLLISION_PASSES):
        gaps = _gaps(robot, out.qpos(robot), pairs, min_distance, cols)
        if not gaps:
            break
        # Penalty rho (g . (x - x_s) - (d_min - d_s))^2 at each close pair, x_s the
        # current solution: its linearised distance is pulled up to d_min.
        x_s = np.concatenate([out.root_pos, out.q], axis=1)
        for t, g, dist in gaps:
            sl = slice(t * k, (t + 1) * k)
            rows.append((t, g))
            rhs[sl] += COLLISION_WEIGHT * g * (min_distance - dist + g @ (x_s[t] - x0[t]))
        blocks = np.zeros((T, k, k))
        for t, g in rows:
            blocks[t] += COLLISION_WEIGHT * np.outer(g, g)
        out = _solve(A + sp.block_diag(list(blocks)).tocsr(), b + rhs, x0, traj, lo, hi)
    return out


COLLISION_PASSES = 3
COLLISION_WEIGHT = 100.0  # per m^2 of missing gap (the keypoint weights are 0.5..4 per m^2)


def _solve(A, b, x0, traj, lo, hi):
    dx = spsolve(A.tocsc(), b).reshape(x0.shape)
    if not np.all(np.isfinite(dx)):
        raise RetargetError("trajectory smoothing diverged (non-finite solution)")
    x = x0 + dx
    return traj._replace(q=np.clip(x[:, 3:], lo, hi), root_pos=x[:, :3])
