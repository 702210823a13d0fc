"""The scene: a robot on a floor and the actor as a skeleton of mocap bodies, facing it.

The actor is built from the human skeleton: one mocap capsule per bone (fixed length),
one sphere for the head, none of them colliding. Its bones are posed every frame from
joint positions (`Scene.actor_mocap`). A small robot's actor may be scaled to the
robot's size so the interaction's geometry (a handshake's reach) stays consistent.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from marrs.kinematics import forward_kinematics
from marrs.skeleton import BONES, HAND_JOINTS, JOINT_INDEX, Skeleton
from retarget.frames import positions_to_mujoco
from retarget.robots import Robot

ACTOR_RGBA = (0.20, 0.40, 0.95, 1.0)  # the paper's colours: actor blue
_SKIP = {JOINT_INDEX[n] for n in ("jaw", "left_eye", "right_eye")}
_THIN = set(HAND_JOINTS)


@dataclass(frozen=True, eq=False)
class Scene:
    model: mujoco.MjModel
    robot: Robot
    actor_bones: tuple[tuple[int, int], ...]  # (child, parent) per mocap bone
    actor_scale: float  # actor drawn at this fraction of its size
    head_mocap: int  # mocap index of the head sphere, -1 when no actor
    floor_geom: int
    robot_geoms: np.ndarray  # (G,) geom ids of the robot

    @property
    def has_actor(self) -> bool:
        return bool(self.actor_bones)

    def actor_mocap(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mocap (pos (M, 3), quat (M, 4)) for actor joint positions (55, 3), MuJoCo world,
        already scaled and placed."""
        child = np.array([c for c, _ in self.actor_bones])
        parent = np.array([p for _, p in self.actor_bones])
        a, b = positions[parent], positions[child]
        mid = 0.5 * (a + b)
        quat = np.empty((len(child) + 1, 4))
        for i, v in enumerate(b - a):
            _quat_z_to(quat[i], v)
        head = positions[JOINT_INDEX["head"]] + np.array([0, 0, 0.07 * self.actor_scale])
        quat[-1] = (1, 0, 0, 0)
        return np.vstack([mid, head]), quat


def _quat_z_to(out: np.ndarray, v: np.ndarray) -> None:
    n = np.linalg.norm(v)
    if n < 1e-9:
        out[:] = (1, 0, 0, 0)
        return
    mujoco.mju_quatZ2Vec(out, v / n)


RENDER_CELL = 0.006  # [m per m of robot height] vertex clustering of visual meshes


def cluster_mesh(vert: np.ndarray, face: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: vertices (V, 3) snapped to a grid of `cell` [m] merge into their
    cluster's mean; faces (F, 3) that collapse are dropped. Every vertex moves less than
    cell * sqrt(3)."""
    key = np.floor(vert / cell).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    out_v = np.zeros((len(first), 3))
    np.add.at(out_v, inv, vert)
    out_v /= np.bincount(inv, minlength=len(first))[:, None]
    f = inv[face]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = np.unique(np.sort(f[keep], axis=1), axis=0, return_index=True)[1]
    return out_v, inv[face][keep][np.sort(f)]


def _simplify_visual_meshes(spec: mujoco.MjSpec, robot: Robot, cell: float) -> None:
    """Give every non-colliding mesh geom (the Menagerie's detailed visual meshes: the
    OP3's are 0.93 M triangles, 5-10 s a frame under software GL) a vertex-clustered copy
    of its mesh. Colliding geoms keep the original meshes, and the bodies' inertias come
    from the files' <inertial> elements, so the physics is unchanged (tested)."""
    m = robot.model
    geoms = [g for g in spec.geoms if g.name]
    by_name = {g.name: g for g in geoms}
    made: dict[int, str] = {}
    for gid in range(m.ngeom):
        if m.geom_type[gid] != mujoco.mjtGeom.mjGEOM_MESH or m.geom_contype[gid] or m.geom_conaffinity[gid]:
            continue
        g = by_name.get(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gid))
        if g is None:
            continue
        mid = int(m.geom_dataid[gid])
        if mid not in made:
            a, n = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
            fa, fn = m.mesh_faceadr[mid], m.mesh_facenum[mid]
            vert, face = cluster_mesh(m.mesh_vert[a:a + n].astype(float), m.mesh_face[fa:fa + fn], cell)
            if len(face) < 4:  # too small to cluster: keep it
                continue
            name = f"{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, mid)}__render"
            mesh = spec.add_mesh(name=name)
            mesh.uservert = vert.reshape(-1).tolist()
            mesh.userface = face.reshape(-1).tolist()
            mesh.scale = [1.0, 1.0, 1.0]
            made[mid] = name
        # the compiled mesh lives in the compiled geom frame (MuJoCo re-centres meshes)
        g.meshname = made[mid]
        g.pos = m.geom_pos[gid].tolist()
        g.quat = m.geom_quat[gid].tolist()
    used = {g.meshname for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)  # the detailed original no geom shows any more


def build_scene(robot: Robot, actor: bool = True, actor_scale: float = 1.0,
                skeleton: Skeleton | None = None, width: int = 960, height: int = 540,
                render_detail: bool = False) -> Scene:
    """Compile the robot's MJCF with a floor, lights and (optionally) the actor's bones.

    Visual meshes are vertex-clustered to RENDER_CELL x the robot's height (OP3: 3 mm)
    for rendering speed unless `render_detail`."""
    spec = robot.spec()
    if not render_detail:
        _simplify_visual_meshes(spec, robot, RENDER_CELL * robot.height)
    spec.visual.global_.offwidth = max(width, 640)
    spec.visual.global_.offheight = max(height, 480)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    # Software GL (EGL on llvmpipe) spends most of a frame on tessellation, the shadow
    # map and reflections: coarse primitives and a small shadow map render 3-4x faster.
    spec.visual.quality.numslices, spec.visual.quality.numstacks = 12, 6
    spec.visual.quality.shadowsize = 1024
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.82, 0.82, 0.80],
                     rgb2=[0.72, 0.72, 0.70], width=256, height=256)
    mat = spec.add_material(name="grid", texrepeat=[8, 8])
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.65, 0.8],
                     rgb2=[0.95, 0.95, 0.97], width=256, height=256)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], diffuse=[0.6, 0.6, 0.6])
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[8, 8, 0.1],
                            material="grid", rgba=[1, 1, 1, 1], contype=1, conaffinity=1)
    bones: list[tuple[int, int]] = []
    if actor:
        skeleton = skeleton or Skeleton.default()
        lengths = np.linalg.norm(skeleton.offsets, axis=1) * actor_scale
        for child, parent in BONES:
            if child in _SKIP or lengths[child] < 1e-6:
                continue
            radius = (0.006 if child in _THIN else 0.028) * actor_scale
            body = spec.worldbody.add_body(name=f"actor_{child}", mocap=True)
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius, lengths[child] / 2, 0],
                          contype=0, conaffinity=0, group=1, rgba=list(ACTOR_RGBA))
            bones.append((child, parent))
        head = spec.worldbody.add_body(name="actor_head", mocap=True)
        head.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.095 * actor_scale, 0, 0],
                      contype=0, conaffinity=0, group=1, rgba=list(ACTOR_RGBA))
    model = spec.compile()
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.body_map.root)
    # Robot geoms: those of bodies in the root's subtree.
    in_robot = np.zeros(model.nbody, dtype=bool)
    for b in range(model.nbody):
        k = b
        while k > 0 and k != root:
            k = model.body_parentid[k]
        in_robot[b] = k == root
    robot_geoms = np.flatnonzero(in_robot[model.geom_bodyid])
    return Scene(model=model, robot=robot, actor_bones=tuple(bones), actor_scale=actor_scale,
                 head_mocap=len(bones) if actor else -1, floor_geom=floor,
                 robot_geoms=robot_geoms)


def place_actor(poses: np.ndarray, scale: float = 1.0,
                skeleton: Skeleton | None = None) -> np.ndarray:
    """Actor poses (T, 56, 3), human y-up world -> joint positions (T, 55, 3) in MuJoCo's
    world, scaled about the origin by `scale` (the robot's root scale keeps the two
    persons' relative placement consistent with the scaled reactor). Computed
    PLACE_CHUNK frames at a time: the kinematics' rotation matrices of a long clip
    would otherwise take ten times the output's memory."""
    poses = np.asarray(poses)
    parts = [positions_to_mujoco(forward_kinematics(poses[a:a + PLACE_CHUNK], skeleton).positions) * scale
             for a in range(0, len(poses), PLACE_CHUNK)]
    return np.concatenate(parts) if parts else positions_to_mujoco(forward_kinematics(poses, skeleton).positions)


PLACE_CHUNK = 1800  # frames of the actor placed at once
