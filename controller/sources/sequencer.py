"""Turn packets as they arrive into the actor's frame sequence, counting what went wrong.

- duplicate (same sequence number as the last frame): dropped.
- out of order (older than the last frame): dropped; the model is causal and already past
  it.
- gap (frames missing): up to `max_fill` missing frames are filled by linear
  interpolation between the frames either side (counted as filled); a longer gap that the
  time since the last frame can explain (at most 1.5 x fps x elapsed + max_fill frames) is
  lost and the next frame starts a new segment (`ActorFrame.new_segment`).
- a jump the time cannot explain (far ahead), or back by more than `restart_after`
  frames: one packet alone changes nothing. It is held as a candidate (counted
  `outlier`) and dropped unless the next packet continues from it (within max_fill + 1),
  which confirms a restarted sender: a new segment starts at the candidate (`restart`).
  So one poisoned sequence number costs one counted packet, never a reset of the model
  nor billions of "lost" frames.
- late: arrival minus send time more than `late_s` above its minimum over the last
  `window_s` (the clocks need not agree: only the spread matters); delivered, and
  counted. A timestamp that would lower that minimum by more than `clock_jump_s` is an
  outlier (`clock_outlier`) and does not move it; `confirm` such packets in a row that
  agree with each other are a sender whose clock changed (`clock_reset`: the minimum
  starts again from them). So one far-future timestamp marks nothing late.
"""

from __future__ import annotations

from collections import Counter, deque
from typing import NamedTuple

import numpy as np

from controller.sources.frame import Packet


class ActorFrame(NamedTuple):
    index: int  # position in the delivered stream, 0, 1, 2, ...
    seq: int  # the sender's sequence number (fills: interpolated between)
    sent: float  # [s] sender's clock
    arrival: float  # [s] controller clock, when the packet was read
    pose: np.ndarray  # (56, 3) float32
    filled: bool = False  # made up to fill a short gap
    new_segment: bool = False  # first frame after a lost gap or a sender restart


class Sequencer:
    def __init__(self, max_fill: int = 6, late_s: float = 0.1, restart_after: int = 90, fps: float = 30.0,
                 window_s: float = 10.0, clock_jump_s: float = 1.0, confirm: int = 3):
        self.max_fill, self.late_s, self.restart_after, self.fps = max_fill, late_s, restart_after, fps
        self.window_s, self.clock_jump_s, self.confirm = window_s, clock_jump_s, confirm
        self.counts: Counter[str] = Counter()
        self.last: ActorFrame | None = None
        self.index = 0
        self._candidate: tuple[Packet, float] | None = None  # a far jump awaiting confirmation
        self._transits: deque[tuple[float, float]] = deque()  # (arrival, transit), minimum at the left
        self._odd_transits: list[float] = []  # consecutive clock outliers

    def accept(self, packet: Packet, arrival: float) -> list[ActorFrame]:
        """The frames this packet makes deliverable, in order (often one, or none)."""
        self.counts["received"] += 1
        last = self.last
        if last is None:
            return self._deliver(packet, arrival, [], False)
        diff = _seq_diff(packet.seq, last.seq)
        if diff == 0:
            self.counts["duplicate"] += 1
            return []
        if -self.restart_after <= diff < 0:
            self.counts["out_of_order"] += 1
            return []
        if 0 < diff and diff - 1 <= self._max_gap(arrival):
            return self._deliver(packet, arrival, self._fill(packet, diff, arrival), diff - 1 > self.max_fill)
        # a jump back beyond restart_after, or ahead further than the time allows
        cand = self._candidate
        if cand is not None and 0 < _seq_diff(packet.seq, cand[0].seq) <= self.max_fill + 1:
            self._candidate = None
            self.counts["restart"] += 1
            out = self._deliver(cand[0], cand[1], [], True)
            return out + self._deliver(packet, arrival, [], False)
        self._candidate = (packet, arrival)
        self.counts["outlier"] += 1
        return []

    def _max_gap(self, arrival: float) -> float:
        """The most frames that can have been missed since the last delivered one."""
        return max(arrival - self.last.arrival, 0.0) * self.fps * 1.5 + self.max_fill

    def _fill(self, packet: Packet, diff: int, arrival: float) -> list[ActorFrame]:
        last = self.last
        missing = diff - 1
        if missing == 0:
            return []
        if missing > self.max_fill:
            self.counts["gap_lost"] += missing
            return []
        self.counts["gap_filled"] += missing
        out = []
        for k in range(1, diff):
            w = k / diff
            pose = ((1 - w) * last.pose + w * packet.pose).astype(np.float32)
            out.append(self._emit(packet.seq - diff + k, (1 - w) * last.sent + w * packet.timestamp,
                                  arrival, pose, filled=True))
        return out

    def _deliver(self, packet: Packet, arrival: float, out: list, new_segment: bool) -> list[ActorFrame]:
        self._candidate = None  # the stream went on: a held jump was an outlier
        if self._late(arrival - packet.timestamp, arrival):
            self.counts["late"] += 1
        out.append(self._emit(packet.seq, packet.timestamp, arrival, packet.pose, new_segment=new_segment))
        return out

    def _late(self, transit: float, arrival: float) -> bool:
        """Whether this transit time is late; keeps the sliding minimum (outliers left out)."""
        q = self._transits
        while q and q[0][0] < arrival - self.window_s:  # older than the window
            q.popleft()
        best = q[0][1] if q else None
        if best is not None and transit < best - self.clock_jump_s:
            odd = self._odd_transits
            if odd and abs(transit - odd[-1]) > self.clock_jump_s:
                odd.clear()
            odd.append(transit)
            if len(odd) < self.confirm:
                self.counts["clock_outlier"] += 1
                return False
            self.counts["clock_reset"] += 1  # the sender's clock changed: start again from it
            q.clear()
            for t in odd:
                self._push(arrival, t)
            odd.clear()
            return False
        self._odd_transits.clear()
        self._push(arrival, transit)
        return transit - q[0][1] > self.late_s

    def _push(self, arrival: float, transit: float) -> None:
        q = self._transits
        while q and q[-1][1] >= transit:  # a monotonic deque: the window's minimum at the left
            q.pop()
        q.append((arrival, transit))

    def _emit(self, seq, sent, arrival, pose, filled=False, new_segment=False) -> ActorFrame:
        f = ActorFrame(self.index, int(seq) & 0xFFFFFFFF, float(sent), arrival, pose, filled, new_segment)
        self.index += 1
        self.counts["delivered"] += 1
        self.last = f
        return f


def _seq_diff(a: int, b: int) -> int:
    """a - b on the uint32 circle, in -2^31 .. 2^31 - 1."""
    d = (a - b) & 0xFFFFFFFF
    return d - (1 << 32) if d >= 1 << 31 else d
