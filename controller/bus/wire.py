"""What reached the servos, measured: the velocity and acceleration of a goal stream over
wall-clock windows (the virtual chain logs every Goal Position with its arrival time).

Velocity over a window W: for each write i, the last write j with t_j - t_i <= W (and at
least 0.8 W later): |g_j - g_i| / (t_j - t_i). Acceleration over W: for writes i, j, k
about W apart, the change of that mean velocity divided by the time between the two
windows' midpoints. A stream whose true velocity and acceleration stay within caps never
exceeds them by these measures (mean values); timing jitter of the measurement is what
`slack_s` allows for.
"""

from __future__ import annotations

import numpy as np

from controller.bus.conversion import Converter
from dynamixel.packet import fast_status_length
from dynamixel.protocol import HEADER, INSTRUCTION_OVERHEAD, STATUS_OVERHEAD

SYNC_HEADER = 4  # start address (2) + data length (2) in SYNC_READ / SYNC_WRITE


def cycle_bytes(n: int, write_len: int, read_len: int, read: str = "sync") -> dict[str, int]:
    """Bytes on the wire for one cycle of n servos (no stuffing assumed)."""
    sync_write = INSTRUCTION_OVERHEAD + SYNC_HEADER + n * (1 + write_len)
    sync_read = INSTRUCTION_OVERHEAD + SYNC_HEADER + n  # FAST_SYNC_READ's is the same size
    # a packet is its header, id and the 2-byte LEN field, then LEN bytes; FAST_SYNC_READ's
    # one packet has no error byte or CRC of its own (the last servo's CRC is the packet's)
    status = (n * (STATUS_OVERHEAD + read_len) if read == "sync"
              else len(HEADER) + 3 + fast_status_length(n, read_len))
    return {"sync_write": sync_write, "sync_read": sync_read, "status_packets": status,
            "total": sync_write + sync_read + status}


def _next(t: np.ndarray, w: float) -> np.ndarray:
    """For each i, the last index j with t_j <= t_i + w."""
    return np.searchsorted(t, t + w, side="right") - 1


def window_velocity(t: np.ndarray, g: np.ndarray, w: float) -> float:
    """Peak |velocity| [unit/s] of goals g (N, n) at times t (N,) [s] over windows of w [s]."""
    t, g = np.asarray(t, float), np.asarray(g, float).reshape(len(t), -1)
    j = _next(t, w)
    span = t[j] - t
    ok = span >= 0.8 * w
    if not ok.any():
        return 0.0
    return float((np.abs(g[j] - g)[ok].max(1) / span[ok]).max())


def window_acceleration(t: np.ndarray, g: np.ndarray, w: float, max_gap: float | None = None) -> float:
    """Peak |acceleration| [unit/s^2] over pairs of adjacent windows of w [s]. With
    `max_gap` [s], windows holding a pause between writes longer than that are left out:
    a writer that stalls mid-motion stops the goals where they were, which no limiter on
    the writes can smooth (`stalls` counts them)."""
    t, g = np.asarray(t, float), np.asarray(g, float).reshape(len(t), -1)
    j = _next(t, w)
    k = j[j]
    ok = (t[j] - t >= 0.8 * w) & (t[k] - t[j] >= 0.8 * w)
    if max_gap is not None:
        ok &= ~_holds_gap(t, k, max_gap)
    if not ok.any():
        return 0.0
    i, j, k = np.nonzero(ok)[0], j[ok], k[ok]
    v1 = (g[j] - g[i]) / (t[j] - t[i])[:, None]
    v2 = (g[k] - g[j]) / (t[k] - t[j])[:, None]
    return float((np.abs(v2 - v1).max(1) / ((t[k] - t[i]) / 2)).max())


def _holds_gap(t: np.ndarray, k: np.ndarray, max_gap: float) -> np.ndarray:
    """For each i, whether some gap between writes i..k[i] exceeds max_gap."""
    big = np.concatenate([[0], np.cumsum(np.diff(t) > max_gap)])  # gaps before each write
    return big[k] - big[np.arange(len(t))] > 0


def stalls(t: np.ndarray, max_gap: float) -> int:
    """Pauses between writes longer than max_gap [s]."""
    return int(np.count_nonzero(np.diff(np.asarray(t, float)) > max_gap))


def chain_goals(chain, table) -> tuple[np.ndarray, np.ndarray]:
    """(times [s], goals [rad] (N, n)) of the sync writes the chain received, one row per
    write that reached every servo of the table (the rows the driver sent together)."""

    logs = [list(chain.servos[r.id].goal_log) for r in table]
    n = min(len(x) for x in logs)
    if n == 0:
        return np.zeros(0), np.zeros((0, len(table)))
    logs = [x[-n:] for x in logs]  # the last n writes of each servo: the same sync writes
    t = np.array([x[0] for x in logs[0]])
    ticks = np.array([[x[k][1] for x in logs] for k in range(n)])
    return t, Converter(table).to_radians(ticks)


def wire_report(t, g, max_velocity: float, max_acceleration: float, slack_s: float = 0.004,
                windows=(0.05, 0.2), accel_window: float = 0.1, max_gap: float = 0.02) -> dict:
    """Peaks over each window and whether they stay within the caps allowing `slack_s` of
    timing jitter at each end of a window (plus one tick of rounding); the acceleration
    leaves out windows with a stall of the writer longer than `max_gap` [s] (counted)."""
    tick = 2 * np.pi / 4096
    out = {"writes": int(len(t))}
    breaches = 0
    for w in windows:
        v = window_velocity(t, g, w)
        limit = max_velocity * (w + 2 * slack_s) / w + 2 * tick / w
        out[f"velocity_{int(w * 1e3)}ms_rad_s"] = round(v, 3)
        breaches += v > limit
    a = window_acceleration(t, g, accel_window, max_gap)
    out["writer_stalls"] = stalls(t, max_gap)
    a_limit = max_acceleration + 4 * max_velocity * slack_s / accel_window ** 2 + 4 * tick / accel_window ** 2
    out[f"acceleration_{int(accel_window * 1e3)}ms_rad_s2"] = round(a, 2)
    breaches += a > a_limit
    out["breaches"] = int(breaches)
    return out
