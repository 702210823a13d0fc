"""Rerun recordings (`.rrd`, for `rerun out.rrd`) of a session: what the live view shows.

`write_rrd(recording, out)` turns a session recording (controller/sinks/recorder.py:
`reactor run --record`, the demo's demo.jsonl) into a rerun recording on the timeline
`session` (seconds since the loop started):

- `world/robot/<body>`: the robot's MuJoCo geometry (each body's geoms merged into one
  mesh, logged once) moved by its body poses at each command (forward kinematics of the
  commanded joints and root);
- `world/actor`, `world/reactor`: the actor as it arrived and the generated reactor frame
  each command carried, as skeletons in the robot's world (scaled as the scene shows them);
- `latency/ms`, `stages/<stage>` [ms], `safety/<counter>`, `state` (running / holding /
  e-stop, as text) and `events` (watchdog, e-stop, errors) as time series and logs.

`reactor run/demo --rrd` write it from the session's recording after the loop, as the
video is: nothing of it runs in a tick.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from controller.errors import ControllerError
from controller.telemetry import CLAMPS, mode_of
from marrs.skeleton import BONES
from retarget.robots import load_robot
from sim.scene import build_scene, place_actor

ACTOR_RGB = (60, 110, 230)
REACTOR_RGB = (220, 60, 50)


def robot_meshes(model) -> list[tuple[int, str, object]]:
    """(body id, name, trimesh in the body's frame) for every body with visible geoms."""
    from mjviser.conversions import merge_geoms

    out = []
    for b in range(1, model.nbody):
        ids = [g for g in range(model.ngeom)
               if model.geom_bodyid[g] == b and model.geom_group[g] < 3 and model.geom_rgba[g, 3] > 0]
        if ids:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
            out.append((b, name, merge_geoms(model, ids)))
    return out


def _bones():
    return np.array(BONES)


def _strips(joints: np.ndarray, bones: np.ndarray) -> np.ndarray:
    """(55, 3) joint positions -> (B, 2, 3) bone segments."""
    return np.stack([joints[bones[:, 1]], joints[bones[:, 0]]], 1)


def blueprint():
    import rerun.blueprint as rrb

    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="world", name="scene"),
        rrb.Vertical(rrb.TimeSeriesView(origin="latency", name="latency [ms]"),
                     rrb.TimeSeriesView(origin="stages", name="stage times [ms]"),
                     rrb.TimeSeriesView(origin="safety", name="safety clamps"),
                     rrb.TextLogView(origin="state", name="state")),
        column_shares=[3, 2]), collapse_panels=True)


def write_rrd(recording, out: str | Path, every: int = 1) -> dict:
    """Write `recording` (a controller.sinks.recorder.Recording) to `out`; every n-th
    command's scene (the plots keep every command). Returns what was written."""
    import rerun as rr

    rec = recording
    if not len(rec.q):
        raise ControllerError("the recording has no joint commands to show")
    robot = load_robot(rec.header["robot"])
    scale = float(rec.header.get("root_scale", 1.0))
    model = build_scene(robot, actor=False).model
    data = mujoco.MjData(model)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stream = rr.RecordingStream("reactor", recording_id=str(rec.header.get("started", "session")))
    stream.save(str(out), default_blueprint=blueprint())
    meshes = robot_meshes(model)
    for _, name, m in meshes:
        colors = np.asarray(m.visual.vertex_colors)[:, :3] if m.visual.kind == "vertex" else None
        stream.log(f"world/robot/{name}", rr.Mesh3D(vertex_positions=np.asarray(m.vertices, np.float32),
                                                   triangle_indices=np.asarray(m.faces, np.uint32),
                                                   vertex_colors=colors), static=True)
    stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    bones = _bones()
    actor_world = place_actor(rec.actor, scale) if len(rec.actor) else None
    reactor_world = place_actor(rec.reactor, scale) if len(rec.reactor) else None
    reactor_at = {int(k): j for j, k in enumerate(rec.reactor_index)}
    # the actor frame that had last arrived when each command went out
    a_idx = (np.clip(np.searchsorted(rec.actor_t, rec.q_t, side="right") - 1, 0, len(rec.actor) - 1)
             if actor_world is not None else None)
    stopped = {e["t"]: e for e in rec.events if e.get("what") == "stop"}
    estop_t = min(stopped) if stopped else None
    last_mode = None
    for n in range(len(rec.q)):
        t = float(rec.q_t[n])
        stream.set_time("session", duration=t)
        if rec.latency[n] is not None:
            stream.log("latency/ms", rr.Scalars(float(rec.latency[n]) * 1e3))
        for k, v in rec.stages[n].items():
            stream.log(f"stages/{k}", rr.Scalars(float(v)))
        for k in CLAMPS:
            stream.log(f"safety/{k}", rr.Scalars(float(rec.clamps[n].get(k, 0))))
        mode = mode_of(rec.state[n], estop_t is not None and t >= estop_t)
        if mode != last_mode:
            stream.log("state", rr.TextLog(f"{mode} (watchdog: {rec.state[n]})",
                                           level="WARN" if mode != "running" else "INFO"))
            last_mode = mode
        if n % every:
            continue
        data.qpos[:] = model.qpos0
        data.qpos[0:3], data.qpos[3:7] = rec.root[n, :3], rec.root[n, 3:]
        data.qpos[robot.qpos_index] = rec.q[n]
        mujoco.mj_kinematics(model, data)
        for b, name, _ in meshes:
            stream.log(f"world/robot/{name}", rr.Transform3D(translation=data.xpos[b],
                                                            quaternion=data.xquat[b][[1, 2, 3, 0]]))
        if a_idx is not None:
            stream.log("world/actor", rr.LineStrips3D(_strips(actor_world[a_idx[n]], bones), colors=ACTOR_RGB,
                                                      radii=0.01))
        j = reactor_at.get(int(rec.q_index[n]))
        if j is not None:
            stream.log("world/reactor", rr.LineStrips3D(_strips(reactor_world[j], bones), colors=REACTOR_RGB,
                                                        radii=0.01))
    for e in rec.events:
        stream.set_time("session", duration=float(e["t"]))
        info = {k: v for k, v in e.items() if k not in ("kind", "t", "what")}
        stream.log("events", rr.TextLog(f"{e['what']} {info}" if info else e["what"],
                                        level="WARN" if e["what"].startswith(("estop", "watchdog")) else "INFO"))
    stream.flush()
    stream.disconnect()
    return {"rrd": str(out), "commands": int(len(rec.q)), "actor_frames": int(len(rec.actor)),
            "reactor_frames": int(len(rec.reactor)), "bodies": len(meshes),
            "bytes": out.stat().st_size}
