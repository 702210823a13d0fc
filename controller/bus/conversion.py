"""Joint radians <-> servo ticks, per servo, vectorised over the table.

ticks = center + direction * (q - zero_offset) * ticks_per_rev / (2 pi).
Goals are clamped to the joint limits before conversion; the limits in ticks
are what the driver writes into Min/Max Position Limit.
"""

from __future__ import annotations

import numpy as np

from controller.bus.errors import BusConfigError
from controller.safety import clip
from dynamixel.control_table import load_control_table
from dynamixel.servo_table import ServoTable


class Converter:
    def __init__(self, table: ServoTable):
        self.table = table
        ct = [load_control_table(r.model) for r in table]
        self.center = np.array([c.center_tick for c in ct], dtype=float)  # (n,) [tick]
        self.ticks_per_rad = np.array([c.ticks_per_revolution for c in ct], dtype=float) / (2 * np.pi)
        self.direction = np.array([r.direction for r in table], dtype=float)
        self.zero_offset = np.array([r.zero_offset for r in table], dtype=float)  # [rad]
        self.velocity_unit = np.array([c.velocity_unit_rpm for c in ct]) * 2 * np.pi / 60.0  # [rad/s]
        self.current_unit = np.array([c.current_unit_a for c in ct])  # [A]
        self.lower = np.array([r.lower for r in table], dtype=float)  # [rad]
        self.upper = np.array([r.upper for r in table], dtype=float)  # [rad]
        max_tick = np.array([c.ticks_per_revolution - 1 for c in ct], dtype=float)
        a, b = self._raw_ticks(self.lower), self._raw_ticks(self.upper)
        lo, hi = np.ceil(np.minimum(a, b)), np.floor(np.maximum(a, b))
        if np.any(lo < 0) or np.any(hi > max_tick):
            bad = [table[i].label for i in np.flatnonzero((lo < 0) | (hi > max_tick))]
            raise BusConfigError(f"joint limits of {bad} fall outside one servo turn (0..4095 ticks) "
                                 "after direction and zero offset")
        self.tick_min, self.tick_max = lo.astype(np.int64), hi.astype(np.int64)  # (n,) Min/Max Position Limit

    def _raw_ticks(self, q: np.ndarray) -> np.ndarray:
        return self.center + self.direction * (q - self.zero_offset) * self.ticks_per_rad

    def check(self, q) -> np.ndarray:
        """(n,) float goals, or BusConfigError naming the joint and value (NaN, inf, shape)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self.table),):
            raise BusConfigError(f"goal has shape {q.shape}; expected ({len(self.table)},), "
                                 f"one value per joint {list(self.table.joints)}")
        bad = ~np.isfinite(q)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise BusConfigError(f"goal for {self.table[i].label} is {float(q[i])!r}; goals must be finite [rad]. "
                                 "Nothing was sent.")
        return q

    def clamp(self, q: np.ndarray) -> np.ndarray:
        return clip(q, self.lower, self.upper)

    def to_ticks(self, q: np.ndarray) -> np.ndarray:
        """Clamped goals [rad] -> integer ticks, always inside Min/Max Position Limit."""
        t = np.rint(self._raw_ticks(self.clamp(q)))
        return clip(t, self.tick_min, self.tick_max).astype(np.int64)

    def to_radians(self, ticks) -> np.ndarray:
        t = np.asarray(ticks, dtype=float)
        return self.direction * (t - self.center) / self.ticks_per_rad + self.zero_offset

    def velocity_to_rad_s(self, units) -> np.ndarray:
        """Present Velocity register units -> joint [rad/s]."""
        return self.direction * np.asarray(units, dtype=float) * self.velocity_unit

    def current_to_amps(self, units) -> np.ndarray:
        """Present Current register units -> [A], in the joint's direction."""
        return self.direction * np.asarray(units, dtype=float) * self.current_unit
