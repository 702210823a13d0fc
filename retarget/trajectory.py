"""A retargeted trajectory on disk: `<stem>.npz` (arrays, joint names, fps, robot) and
`<stem>.csv` (one row per frame: time [s], joint angles [rad] in the robot's order, root
position [m] and orientation quaternion w, x, y, z), for tools outside the project.

`TrajectoryWriter` writes them chunk by chunk, in memory that does not grow with the
clip: each chunk's CSV rows are appended and flushed at once (after a crash the CSV holds
every frame written so far), its arrays go to raw files beside the output, and `close()`
streams those into the `.npz` (uncompressed, as `np.savez` writes it) and removes them.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from retarget.quality import Quality, QualityAccumulator
from retarget.retargeter import Retargeter, Trajectory, join

ARRAYS = ("q", "root_pos", "root_quat")  # the per-frame arrays of the .npz, float32
_COPY = 1 << 20  # bytes per block when the raw arrays are streamed into the .npz


class TrajectoryWriter:
    """`w = TrajectoryWriter(stem, robot, fps); w.write(chunk)...; npz, csv = w.close()`."""

    def __init__(self, stem: str | Path, robot, fps: float):
        self.npz, self.csv = Path(f"{stem}.npz"), Path(f"{stem}.csv")
        self.robot, self.fps = robot, float(fps)
        self.frames = 0
        self._widths: dict[str, int] = {}
        self._raw = {name: open(self._raw_path(name), "wb") for name in ARRAYS}
        self._csv = open(self.csv, "w")
        cols = ["time", *robot.joint_names, "root_x", "root_y", "root_z",
                "root_qw", "root_qx", "root_qy", "root_qz"]
        self._csv.write(",".join(cols) + "\n")
        self._csv.flush()

    def _raw_path(self, name: str) -> Path:
        return self.npz.with_name(f"{self.npz.name}.{name}.part")

    def write(self, traj: Trajectory) -> None:
        """Append one chunk (consecutive frames)."""
        t = (self.frames + np.arange(len(traj.q))) / self.fps
        for name in ARRAYS:
            a = np.ascontiguousarray(getattr(traj, name), dtype=np.float32)
            self._widths.setdefault(name, a.shape[1])
            self._raw[name].write(a.tobytes())
        np.savetxt(self._csv, np.column_stack([t, traj.q, traj.root_pos, traj.root_quat]),
                   delimiter=",", fmt="%.6f")
        self._csv.flush()
        self.frames += len(traj.q)

    def close(self) -> tuple[Path, Path]:
        """Finish both files; -> (npz, csv) paths."""
        self._csv.close()
        for f in self._raw.values():
            f.close()
        widths = {"q": self.robot.n_joints, "root_pos": 3, "root_quat": 4} | self._widths
        with zipfile.ZipFile(self.npz, "w", zipfile.ZIP_STORED, allowZip64=True) as z:
            for name in ARRAYS:
                raw = self._raw_path(name)
                with z.open(f"{name}.npy", "w", force_zip64=True) as out, open(raw, "rb") as src:
                    np.lib.format.write_array_header_2_0(
                        out, {"descr": np.lib.format.dtype_to_descr(np.dtype(np.float32)),
                              "fortran_order": False, "shape": (self.frames, widths[name])})
                    while block := src.read(_COPY):
                        out.write(block)
                raw.unlink()
            small = {"joint_names": np.array(self.robot.joint_names), "fps": np.array(self.fps),
                     "robot": np.array(self.robot.name)}
            for name, a in small.items():
                with z.open(f"{name}.npy", "w") as out:
                    np.lib.format.write_array(out, a, allow_pickle=False)
        return self.npz, self.csv


def write_trajectory(stem: str | Path, robot, traj: Trajectory) -> tuple[Path, Path]:
    """Write `<stem>.npz` and `<stem>.csv` of a whole trajectory; -> their paths."""
    w = TrajectoryWriter(stem, robot, traj.fps)
    w.write(traj)
    return w.close()


class Retargeted(NamedTuple):
    traj: Trajectory  # the whole trajectory without its targets (T, 0, 3): what simulation needs
    quality: Quality
    npz: Path
    csv: Path


def retarget_to_files(rt: Retargeter, clip, stem: str | Path, offline: bool = True,
                      progress=None) -> Retargeted:
    """`rt.stream(clip)` chunk by chunk into `<stem>.npz` / `.csv` and the quality figures:
    memory grows only by the joint and root arrays (~25 MB per hour of an OP3 clip), not
    by the smoother's per-frame Jacobians. `progress(n)` as for `Retargeter.stream`."""
    writer = TrajectoryWriter(stem, rt.robot, rt.config.fps)
    acc = QualityAccumulator(rt.robot, rt.config.fps)
    kept = []
    for chunk in rt.stream(clip, offline, progress=progress):
        writer.write(chunk)
        acc.add(chunk)
        kept.append(chunk._replace(targets=chunk.targets[:, :0]))
    npz, csv = writer.close()
    return Retargeted(join(kept, rt.config.fps, rt.robot.n_joints), acc.result(), npz, csv)
