"""Where safe joint commands go: the MuJoCo simulation, the Dynamixel bus (real or the
virtual chain backed by the simulation), and the session recorder.

A sink takes loop-rate commands and runs at its own rate (controller.stages.Sink):

    q0 = sink.start(q_rest, root_pos, root_quat, now)   # -> the pose to start from [rad]
    sink.command(now, q, root_pos, root_quat, actor)    # a tick with a command
    sink.idle(now)                                      # a tick without one
    sink.torque_off(now)                                # e-stop
    metrics = sink.close()
    sink.fault                                          # None, or why the sink stopped
    sink.observe(rec)                                   # optional: each command's Telemetry
                                                        # (controller/telemetry.py; ROS 2)

Beside the sinks, observers get the same records without commanding anything: the live
view (view.py). rerun.py writes a recording for rerun from a session recording.
"""

from controller.sinks.recorder import Recorder, Recording, read_recording

__all__ = ["Recorder", "Recording", "read_recording"]
