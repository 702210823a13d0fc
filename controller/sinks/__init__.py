"""Where safe joint commands go: the MuJoCo simulation, the Dynamixel bus (real or the
virtual chain backed by the simulation), and the session recorder.

A sink takes loop-rate commands and runs at its own rate (controller.stages.Sink):

    q0 = sink.start(q_rest, root_pos, root_quat, now)   # -> the pose to start from [rad]
    sink.command(now, q, root_pos, root_quat, actor)    # a tick with a command
    sink.idle(now)                                      # a tick without one
    sink.torque_off(now)                                # e-stop
    metrics = sink.close()
    sink.measured_q()                                   # the joints it measured, or None
    sink.fault                                          # None, or why the sink stopped

Observers (controller.stages.Observer) get each command's Telemetry record
(controller/telemetry.py) and the session's events without commanding anything: the live
view (view.py) and the ROS 2 sink (ros2.py, a sink that publishes what it observes).
rerun.py writes a recording for rerun from a session recording.
"""

from controller.sinks.recorder import Recorder, Recording, read_recording

__all__ = ["Recorder", "Recording", "read_recording"]
