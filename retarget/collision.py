"""Self-collision avoidance for the IK: mink's CollisionAvoidanceLimit, with only the
pairs it actually constrains in the QP.

mink's limit hands the QP one row per geom pair of the body map (206 on the G1, most of
them far apart: an all-zero row with an infinite bound each frame), and the QP's cost
grows with its rows. This one gives the rows of the pairs within the detection distance
only (usually none to a handful); the constraint the QP sees is the same.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from mink.limits.collision_avoidance_limit import compute_contact_normal_jacobian
from mink.limits.limit import Constraint


class CompactCollisionLimit(mink.CollisionAvoidanceLimit):
    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        model, data = self.model, configuration.data
        distmax = self.collision_detection_distance
        if self.broadphase and self.max_num_contacts >= self.broadphase_min_pairs:
            indices = self._broadphase_survivors(data)
        else:
            indices = range(self.max_num_contacts)
        rows, bounds = [], []
        for idx in indices:
            g1, g2 = self.geom_id_pairs[idx]
            dist = mujoco.mj_geomDistance(model, data, g1, g2, distmax, self._fromto)
            if abs(dist - distmax) < 1e-12:  # farther than the detection distance
                continue
            row = compute_contact_normal_jacobian(model, data, g1, g2, self._fromto, self._normal,
                                                  self._jac1, self._jac2)
            gap = dist - self.minimum_distance_from_collisions
            bounds.append((self.gain * gap / dt if gap > 0 else 0.0) + self.bound_relaxation)
            rows.append(-row if dist >= 0 else row)
        if not rows:
            return Constraint()
        return Constraint(G=np.array(rows), h=np.array(bounds))
