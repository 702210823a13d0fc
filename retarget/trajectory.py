"""A retargeted trajectory on disk: `<stem>.npz` (arrays, joint names, fps, robot) and
`<stem>.csv` (one row per frame: time [s], joint angles [rad] in the robot's order, root
position [m] and orientation quaternion w, x, y, z), for tools outside the project."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from retarget.retargeter import Trajectory


def write_trajectory(stem: str | Path, robot, traj: Trajectory) -> tuple[Path, Path]:
    """Write `<stem>.npz` and `<stem>.csv`; -> their paths."""
    npz = Path(f"{stem}.npz")
    np.savez(npz, q=traj.q.astype(np.float32), root_pos=traj.root_pos.astype(np.float32),
             root_quat=traj.root_quat.astype(np.float32), joint_names=np.array(robot.joint_names),
             fps=traj.fps, robot=robot.name)
    csv = Path(f"{stem}.csv")
    t = np.arange(len(traj.q)) / traj.fps
    cols = ["time", *robot.joint_names, "root_x", "root_y", "root_z",
            "root_qw", "root_qx", "root_qy", "root_qz"]
    data = np.column_stack([t, traj.q, traj.root_pos, traj.root_quat])
    np.savetxt(csv, data, delimiter=",", header=",".join(cols), comments="", fmt="%.6f")
    return npz, csv
