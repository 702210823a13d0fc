"""The actor from ROS 2 (`--source ros2:/tf`, `ros2:/TOPIC?prefix=mocap/&fps=30`): the
actor's pose as TF (`tf2_msgs/TFMessage`), one TF tree under a frame prefix (default
`actor/`): `PREFIX/pelvis` under the world frame (z up, metres), every other joint of the
ReGenNet skeleton under its parent with its local rotation (controller/ros2/__init__.py;
what `--sink ros2` publishes). Messages may carry a whole tree or part of one: a frame is
complete when every joint has arrived with the same stamp.

A receiver thread waits on the DDS reader, stamps each complete tree with its arrival
time, validates it like a UDP frame (finite, rotations within a turn, root within 100 m)
and sequences it (controller/sources/sequencer.py) by its stamp at `fps`: a stamp one
frame period later is the next frame, so lost messages show as gaps.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from urllib.parse import parse_qs

import numpy as np

from controller.errors import ControllerError
from controller.ros2 import Ros2Options, dds_topic, participant, pose_from_tf
from controller.sources.frame import BadPacket, Packet, check_pose
from controller.sources.receiver import start_receiver, take_frames
from controller.sources.sequencer import ActorFrame, Sequencer
from marrs.skeleton import JOINT_NAMES


def parse_spec(spec: str) -> tuple[str, str, float]:
    """'ros2:/tf?prefix=actor/&fps=30' -> (topic, prefix, fps)."""
    rest = spec[len("ros2:"):]
    topic, _, query = rest.partition("?")
    q = {k: v[-1] for k, v in parse_qs(query, keep_blank_values=True).items()}
    unknown = set(q) - {"prefix", "fps"}
    if unknown:
        raise ControllerError(f"source {spec!r}: unknown option(s) {sorted(unknown)}; "
                              "options are prefix and fps")
    topic = topic or "/tf"
    dds_topic(topic)
    try:
        fps = float(q.get("fps", 30.0))
    except ValueError:
        raise ControllerError(f"source {spec!r}: fps must be a number") from None
    if not 1.0 <= fps <= 1000.0:
        raise ControllerError(f"source {spec!r}: fps {fps} outside 1..1000")
    return topic, q.get("prefix", "actor/"), fps


class Ros2Source:
    def __init__(self, topic: str = "/tf", prefix: str = "actor/", fps: float = 30.0,
                 options: Ros2Options | None = None, clock=None, sequencer: Sequencer | None = None):
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from controller.ros2.messages import TFMessage

        o = options or Ros2Options()
        self.name = f"ros2:{topic} (domain {o.domain}, frames {prefix}*)"
        self.prefix, self.fps = prefix, fps
        self.sequencer = sequencer or Sequencer()
        self.rejected: Counter[str] = Counter()
        self.ended = False
        self.estop_requested = False
        self.fault: str | None = None  # set if the receiver thread dies
        self._now = clock.now if clock is not None else time.perf_counter
        self._frames: deque[ActorFrame] = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self.dp = participant(o.domain)
        self.reader = DataReader(self.dp, Topic(self.dp, dds_topic(topic), TFMessage, qos=o.qos()), qos=o.qos())
        self._waitset = WaitSet(self.dp)
        self._waitset.attach(ReadCondition(self.reader, SampleState.Any | ViewState.Any | InstanceState.Any))
        self._partial: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._partial_stamp: float | None = None
        self._t0: float | None = None  # the first frame's stamp
        self._thread = start_receiver(self, self._receive, "ros2-source")

    def _receive(self) -> None:
        from cyclonedds.internal import InvalidSample
        from cyclonedds.util import duration

        from controller.ros2.messages import seconds

        while not self._stop.is_set():
            self._waitset.wait(duration(milliseconds=50))
            for msg in self.reader.take(N=64):
                if isinstance(msg, InvalidSample):  # a writer went away: no data
                    continue
                arrival = self._now()
                for tf in msg.transforms:
                    if not tf.child_frame_id.startswith(self.prefix):
                        continue
                    st = seconds(tf.header.stamp)
                    if st != self._partial_stamp:
                        self._partial, self._partial_stamp = {}, st
                    t, r = tf.transform.translation, tf.transform.rotation
                    self._partial[tf.child_frame_id] = (np.array([t.x, t.y, t.z]), np.array([r.x, r.y, r.z, r.w]))
                self._take_complete(arrival)

    def _take_complete(self, arrival: float) -> None:
        if len(self._partial) < len(JOINT_NAMES):
            return
        frames, st = self._partial, self._partial_stamp
        self._partial, self._partial_stamp = {}, None
        try:
            pose = check_pose(pose_from_tf(frames, self.prefix))
        except BadPacket as e:
            self.rejected[e.reason] += 1
            return
        except ControllerError:
            self.rejected["frames"] += 1
            return
        if self._t0 is None:
            self._t0 = st
        seq = int(round((st - self._t0) * self.fps)) & 0xFFFFFFFF
        with self._cond:
            self._frames.extend(self.sequencer.accept(Packet("frame", seq, st, pose), arrival))
            self._cond.notify_all()

    def poll(self, timeout: float) -> list[ActorFrame]:
        return take_frames(self, timeout)

    def stats(self) -> dict:
        return {"source": self.name, **dict(self.sequencer.counts),
                "rejected": dict(self.rejected), "rejected_total": sum(self.rejected.values()),
                "fault": self.fault}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.reader = self._waitset = self.dp = None
