"""The ROS 2 sink (`--sink ros2`): publishes, over Cyclone DDS with ROS 2's conventions,

- `sensor_msgs/JointState` of the safe command on `/joint_commands` and of the joints a
  measuring sink read (the simulation or the servos) on `/joint_states`;
- `tf2_msgs/TFMessage` on `/tf`: the actor's and the generated reactor's poses as one TF
  tree each (`actor/pelvis`, `actor/left_hip`, ...; `reactor/...`) under the world frame.

The loop hands each command's record to `observe` (controller/telemetry.py), which only
leaves it in a one-slot mailbox; a publisher thread serialises and writes. When the thread
is behind, the older record is replaced (counted as dropped): ROS 2 subscribers may miss
an update, the loop never waits for them.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from controller.ros2 import Ros2Options, participant, persons_tf
from controller.telemetry import Telemetry


class Ros2Sink:
    name = "ros2"
    measured = False  # a controller.stages.Sink and Observer that publishes; it measures nothing
    fall = None

    def __init__(self, joint_names, options: Ros2Options | None = None, skeleton=None):
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        from controller.ros2.messages import JointState, TFMessage

        self.options = o = options or Ros2Options()
        self.joint_names = list(joint_names)
        self.skeleton = skeleton
        self.fault: str | None = None
        self.dp = participant(o.domain)
        qos = o.qos()
        self._writers = {
            "joint_commands": DataWriter(self.dp, Topic(self.dp, o.topic("joint_commands"), JointState, qos=qos), qos=qos),
            "joint_states": DataWriter(self.dp, Topic(self.dp, o.topic("joint_states"), JointState, qos=qos), qos=qos),
            "tf": DataWriter(self.dp, Topic(self.dp, o.topic("tf"), TFMessage, qos=qos), qos=qos),
        }
        self._slot: Telemetry | None = None
        self._cond = threading.Condition()
        self._stop = False
        self.published = 0
        self.dropped = 0
        self.publish_ms: list[float] = []
        self._reactor_pose = None
        self._thread = threading.Thread(target=self._run, name="ros2-sink", daemon=True)
        self._thread.start()

    # -- the sink's side of the loop ---------------------------------------------------------
    def start(self, q_rest, root_pos, root_quat, now: float) -> np.ndarray:
        return np.asarray(q_rest, float)

    def command(self, now: float, q, root_pos, root_quat, actor=None) -> None:
        pass  # the whole record comes through observe()

    def observe(self, rec: Telemetry) -> None:
        with self._cond:
            if self._slot is not None:
                self.dropped += 1
            self._slot = rec
            self._cond.notify()

    def idle(self, now: float) -> None:
        pass  # its thread publishes what the observers hand it

    def measured_q(self) -> None:
        return None  # it publishes what the measuring sinks read

    def event(self, t: float, what: str, info: dict) -> None:
        pass  # an observer (controller.stages.Observer) that publishes commands only

    def torque_off(self, now: float) -> None:
        pass

    # -- the publisher thread ----------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self._cond:
                while self._slot is None and not self._stop:
                    self._cond.wait()
                rec, self._slot = self._slot, None
                if rec is None:
                    return
            t = time.perf_counter()
            try:
                self.publish(rec, time.time())
            except Exception as e:  # noqa: BLE001 - a DDS failure stops publishing, not the loop
                self.fault = f"ros2: {type(e).__name__}: {e}"
                return
            self.publish_ms.append((time.perf_counter() - t) * 1e3)
            self.published += 1

    def publish(self, rec: Telemetry, now: float) -> None:
        from controller.ros2.messages import (
            Header,
            JointState,
            Quaternion,
            TFMessage,
            Transform,
            TransformStamped,
            Vector3,
            stamp,
        )

        o = self.options
        head = Header(stamp=stamp(now), frame_id=o.frame_id)
        self._writers["joint_commands"].write(JointState(header=head, name=self.joint_names,
                                                         position=[float(v) for v in rec.q]))
        if rec.measured is not None:
            self._writers["joint_states"].write(JointState(header=head, name=self.joint_names,
                                                           position=[float(v) for v in rec.measured]))
        if rec.reactor_pose is not None:
            self._reactor_pose = rec.reactor_pose
        tfs = []
        for prefix, pose in (("actor/", rec.actor_pose), ("reactor/", self._reactor_pose)):
            if pose is None:
                continue
            for frame, parent, tr, q in persons_tf(pose, prefix, self.skeleton if prefix == "actor/" else None):
                tfs.append(TransformStamped(
                    header=Header(stamp=head.stamp, frame_id=parent or o.frame_id), child_frame_id=frame,
                    transform=Transform(Vector3(*(float(v) for v in tr)), Quaternion(*(float(v) for v in q)))))
        if tfs:
            self._writers["tf"].write(TFMessage(transforms=tfs))

    def close(self) -> dict:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=2.0)
        ms = np.array(self.publish_ms) if self.publish_ms else np.zeros(1)
        out = {"sink": self.name, "domain": self.options.domain,
               "topics": {k: self.options.topic(k) for k in ("joint_commands", "joint_states", "tf")},
               "qos": {"reliability": self.options.reliability, "depth": self.options.depth,
                       "durability": self.options.durability},
               "published": self.published, "dropped": self.dropped, "fault": self.fault,
               "publish_ms_p50": round(float(np.percentile(ms, 50)), 3),
               "publish_ms_p99": round(float(np.percentile(ms, 99)), 3)}
        self.dp = None
        self._writers.clear()
        return out
