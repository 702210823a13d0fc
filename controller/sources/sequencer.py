"""Turn packets as they arrive into the actor's frame sequence, counting what went wrong.

- duplicate (same sequence number as the last frame): dropped.
- out of order (older than the last frame): dropped; the model is causal and already past
  it. A jump back of more than `restart_after` frames is taken as a restarted sender: a new
  segment starts.
- gap (frames missing): up to `max_fill` missing frames are filled by linear
  interpolation between the frames either side (counted as filled); a longer gap is lost
  and the next frame starts a new segment (`ActorFrame.new_segment`).
- late: arrival minus send time more than `late_s` above the best seen so far (the clocks
  need not agree: only the spread matters); delivered, and counted.
"""

from __future__ import annotations

from collections import Counter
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
    def __init__(self, max_fill: int = 6, late_s: float = 0.1, restart_after: int = 90):
        self.max_fill, self.late_s, self.restart_after = max_fill, late_s, restart_after
        self.counts: Counter[str] = Counter()
        self.last: ActorFrame | None = None
        self.index = 0
        self._best_transit: float | None = None

    def accept(self, packet: Packet, arrival: float) -> list[ActorFrame]:
        """The frames this packet makes deliverable, in order (often one, or none)."""
        self.counts["received"] += 1
        transit = arrival - packet.timestamp
        if self._best_transit is None or transit < self._best_transit:
            self._best_transit = transit
        late = transit - self._best_transit > self.late_s
        last = self.last
        new_segment = False
        out: list[ActorFrame] = []
        if last is not None:
            diff = _seq_diff(packet.seq, last.seq)
            if diff == 0:
                self.counts["duplicate"] += 1
                return []
            if diff < 0 and -diff <= self.restart_after:
                self.counts["out_of_order"] += 1
                return []
            if diff < 0:
                self.counts["restart"] += 1
                new_segment = True
            elif diff > 1:
                missing = diff - 1
                if missing <= self.max_fill:
                    self.counts["gap_filled"] += missing
                    for k in range(1, diff):
                        w = k / diff
                        pose = ((1 - w) * last.pose + w * packet.pose).astype(np.float32)
                        out.append(self._emit(packet.seq - diff + k, (1 - w) * last.sent + w * packet.timestamp,
                                              arrival, pose, filled=True))
                else:
                    self.counts["gap_lost"] += missing
                    new_segment = True
        if late:
            self.counts["late"] += 1
        out.append(self._emit(packet.seq, packet.timestamp, arrival, packet.pose,
                              new_segment=new_segment))
        return out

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
