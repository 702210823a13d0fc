"""The two graphs the evaluator convolves over: the two-person SMPL-X joint graph, and
a coarse graph of body parts it is pooled onto.

Joint graph: per person the 55 SMPL-X joints plus one node for the root translation
(joined to the pelvis, as ACTOR's and ReGenNet's recognition models append it); actor
nodes 0..55, reactor nodes 56..111. Edges: each person's kinematic tree, plus
cross-person edges (pelvis, wrists, head, translation) so one layer relates the bodies.

Part graph: per person 8 parts (torso, head, two legs, two arms, two hands: each hand =
its wrist and 15 finger joints); actor parts 0..7, reactor 8..15; the parts' tree plus
cross-person edges between torsos, heads and all pairs of hands.

Both use ST-GCN's spatial partitions plus one for the other person: 0 = self,
1 = towards the root, 2 = away from it, 3 = the other person.
"""

from __future__ import annotations

import numpy as np

from marrs.skeleton import JOINT_INDEX, JOINT_NAMES, N_JOINTS, PARENTS

NODES_PER_PERSON = N_JOINTS + 1  # 55 joints + translation
TRANSL_NODE = N_JOINTS
N_NODES = 2 * NODES_PER_PERSON
PARTITIONS = 4
CROSS_JOINTS = ("pelvis", "left_wrist", "right_wrist", "head")

PARTS = ("torso", "head", "left_leg", "right_leg", "left_arm", "right_arm", "left_hand", "right_hand")
PART_PARENT = (-1, 0, 0, 0, 0, 0, 4, 5)
PART_CROSS = ((0, 0), (1, 1), (6, 6), (7, 7), (6, 7), (7, 6))
N_PARTS = 2 * len(PARTS)


def _part_of(name: str) -> str:
    if name in ("pelvis", "spine1", "spine2", "spine3", "transl"):
        return "torso"
    if name in ("neck", "head", "jaw", "left_eye", "right_eye"):
        return "head"
    side = name.split("_")[0]
    if any(k in name for k in ("hip", "knee", "ankle", "foot")):
        return f"{side}_leg"
    if any(k in name for k in ("collar", "shoulder", "elbow")):
        return f"{side}_arm"
    return f"{side}_hand"  # wrist and fingers


def _normalise(a: np.ndarray) -> np.ndarray:
    """Normalise each node's incoming weights per partition (ST-GCN's D^-1)."""
    deg = a.sum(0, keepdims=True)
    return np.divide(a, deg, out=np.zeros_like(a), where=deg > 0)


def _partitioned(parent: list[int], per_person: int, cross: list[tuple[int, int]]) -> np.ndarray:
    """(4, V, V) with out[k, i, j] = weight of node i's input into node j."""
    v = 2 * per_person
    a = np.zeros((PARTITIONS, v, v))
    for p in range(2):
        o = p * per_person
        for j in range(per_person):
            a[0, o + j, o + j] = 1.0
            if parent[j] >= 0:
                c, q = o + j, o + parent[j]
                a[1, c, q] = 1.0  # a child feeds its parent: towards the root
                a[2, q, c] = 1.0  # a parent feeds its child: away from the root
    for i, j in cross:
        a[3, i, per_person + j] = a[3, per_person + j, i] = 1.0
    return np.stack([_normalise(x) for x in a]).astype(np.float32)


def joint_adjacency() -> np.ndarray:
    """Partitioned adjacency of the joint graph, (4, 112, 112)."""
    cross = [(JOINT_INDEX[n], JOINT_INDEX[n]) for n in CROSS_JOINTS] + [(TRANSL_NODE, TRANSL_NODE)]
    return _partitioned(list(PARENTS) + [0], NODES_PER_PERSON, cross)


def part_adjacency() -> np.ndarray:
    """Partitioned adjacency of the part graph, (4, 16, 16)."""
    return _partitioned(list(PART_PARENT), len(PARTS), list(PART_CROSS))


def part_pooling() -> np.ndarray:
    """(112, 16): column j averages the joint nodes of part j."""
    names = list(JOINT_NAMES) + ["transl"]
    m = np.zeros((N_NODES, N_PARTS))
    for p in range(2):
        for j, n in enumerate(names):
            m[p * NODES_PER_PERSON + j, p * len(PARTS) + PARTS.index(_part_of(n))] = 1.0
    return (m / m.sum(0, keepdims=True)).astype(np.float32)
