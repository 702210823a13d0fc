"""The live view (`--view [HOST:]PORT`): a web page, served by viser in a process of its
own, with the robot's MuJoCo scene (mjviser: the robot as the measuring sink sees it,
the actor's skeleton as the scene's bones), the generated reactor's skeleton (red), live
plots of the latency, the stage times and the safety filter's clamps, and the state
(running / holding / e-stop) with the session's counters.

The loop never waits for it: `observe` (in the tick, controller/telemetry.py) puts a
small record on a bounded queue without blocking and drops it when the queue is full
(a slow or absent browser, a stalled view process); the queue's feeder thread and the
view process run at normal priority, under the loop's SCHED_FIFO. The view process
drains the queue, keeps every record for the plots, and sends the scene to the browsers
at most 30 times a second. It binds 127.0.0.1 unless another address is named.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import socket
import time
from collections import deque

import mujoco
import numpy as np

from controller.errors import ControllerError
from controller.realtime import leave
from controller.telemetry import CLAMPS, Telemetry, mode_of
from marrs.skeleton import BONES, Skeleton
from retarget.robots import load_robot
from sim.scene import build_scene, place_actor

DEFAULT_HOST = "127.0.0.1"
QUEUE_SIZE = 16  # records waiting for the view process; more are dropped
SCENE_HZ = 30.0
PLOT_HZ = 4.0
HISTORY = 600  # plotted records (20 s at 30 Hz)
STAGES = ("receive", "model", "retarget", "safety", "sinks", "observe", "tick")
_TIME_X = {"x": {"time": False}}  # session seconds, not dates


def parse_address(text: str) -> tuple[str, int]:
    """'[HOST:]PORT' -> (host, port); HOST defaults to 127.0.0.1, PORT 0 picks a free one."""
    host, sep, port = text.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        raise ControllerError(f"view address {text!r}: use [HOST:]PORT, e.g. 8080 or 0.0.0.0:8080") from None
    if not 0 <= p <= 65535:
        raise ControllerError(f"view address {text!r}: port {p} outside 0..65535")
    host = host.strip("[]") if sep else DEFAULT_HOST
    return host or DEFAULT_HOST, p


def port_holder(port: int) -> str | None:
    """'pid 123 (python3 -m http.server)' for the process listening on TCP `port`, if this
    user can see it (Linux /proc), else None."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if len(f) > 9 and f[3] == "0A" and int(f[1].rsplit(":", 1)[1], 16) == port:  # LISTEN
                inodes.add(f[9])
    if not inodes:
        return None
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:[") and link[8:-1] in inodes:
                try:
                    cmd = open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode().strip()
                except OSError:
                    cmd = "?"
                return f"pid {pid} ({cmd[:120]})"
    return None


def check_port(host: str, port: int) -> None:
    """Raise, naming the port and its holder, when (host, port) cannot be bound."""
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            holder = port_holder(port) if e.errno == 98 else None
            who = f"; held by {holder}" if holder else ""
            raise ControllerError(f"view: cannot serve on {host}:{port} ({e.strerror}{who}); "
                                  "pick another port with --view [HOST:]PORT") from None


class LiveView:
    """The loop's side of the view: spawns the view process, feeds it, closes it."""

    name = "view"

    def __init__(self, address: str, robot: str, scale: float = 1.0, actor_offsets=None,
                 linger: float = 0.0, timeout: float = 120.0):
        host, port = parse_address(address)
        check_port(host, port)
        ctx = mp.get_context("spawn")
        self._q = ctx.Queue(maxsize=QUEUE_SIZE)
        here, there = ctx.Pipe()
        self.proc = ctx.Process(target=serve, name="reactor-view", daemon=True,
                                args=(there, self._q, host, port, robot, float(scale),
                                      None if actor_offsets is None else np.asarray(actor_offsets)))
        self.proc.start()
        there.close()
        self.linger = linger
        self.sent = self.dropped = 0
        self._pending: list = []  # events the full queue refused: sent with the next record
        if not here.poll(timeout):
            self.proc.kill()
            raise ControllerError(f"view: the view process did not start within {timeout:.0f} s")
        try:
            kind, info = here.recv()
        except EOFError:
            kind, info = "error", f"the view process died (exit code {self.proc.exitcode})"
        if kind != "ready":
            self.proc.join(5)
            raise ControllerError(f"view: {info}")
        self.port = info
        self.url = f"http://{'[' + host + ']' if ':' in host else host}:{info}"
        self._q.put(("hello", time.time()))  # starts the queue's feeder thread here, not in a tick

    def _put(self, item) -> bool:
        try:
            self._q.put_nowait(item)
            return True
        except queue.Full:
            return False

    def observe(self, rec: Telemetry) -> None:
        while self._pending and self._put(self._pending[0]):
            self._pending.pop(0)
        if self._put(("tick", payload(rec))):
            self.sent += 1
        else:
            self.dropped += 1

    def event(self, t: float, what: str, info: dict) -> None:
        item = ("event", t, what, {k: v for k, v in info.items() if isinstance(v, (str, int, float, list))})
        if self._pending or not self._put(item):
            self._pending.append(item)

    def _cpu_s(self) -> float | None:
        """The view process's CPU time so far [s] (Linux)."""
        try:
            f = open(f"/proc/{self.proc.pid}/stat").read().rsplit(")", 1)[1].split()
            return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            return None

    def close(self) -> dict:
        cpu = self._cpu_s()
        for item in [*self._pending, ("end", self.linger)]:
            try:
                self._q.put(item, timeout=1.0)
            except queue.Full:
                break
        self.proc.join(self.linger + 10.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
        self._q.close()
        return {"observer": self.name, "url": self.url, "sent": self.sent, "dropped": self.dropped,
                "process_cpu_s": None if cpu is None else round(cpu, 2)}


def _f32(a):
    return None if a is None else np.asarray(a, np.float32)


def payload(rec: Telemetry) -> dict:
    """What the view process needs of a record (float32 arrays, plain numbers)."""
    f32 = _f32
    return {"t": rec.t, "q": f32(rec.q), "measured": f32(rec.measured), "root": np.asarray(rec.root, float),
            "actor": f32(rec.actor), "reactor": f32(rec.reactor_pose), "latency": rec.latency,
            "stages": rec.stages, "clamps": rec.clamps, "mode": rec.mode, "watchdog": rec.watchdog,
            "commands": rec.commands, "misses": rec.deadline_misses}


# -- the view process --------------------------------------------------------------------------
def serve(conn, q, host: str, port: int, robot_name: str, scale: float, actor_offsets) -> None:
    leave()  # spawned by a SCHED_FIFO thread maybe: the view runs at normal priority
    try:
        page = ViewPage(host, port, robot_name, scale, actor_offsets)
    except Exception as e:  # noqa: BLE001 - reported to the parent, which raises
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready", page.server.get_port()))
    conn.close()
    page.run(q)


class ViewPage:
    def __init__(self, host, port, robot_name, scale, actor_offsets):
        import viser
        from mjviser import ViserMujocoScene

        self.robot = load_robot(robot_name)
        self.scale = scale
        sk = Skeleton(offsets=actor_offsets) if actor_offsets is not None else None
        self.scene = build_scene(self.robot, actor=True, actor_scale=scale, skeleton=sk, width=64, height=64)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.bones = np.array(BONES)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        if port and self.server.get_port() != port:  # viser moves on to the next free port
            got = self.server.get_port()
            self.server.stop()
            raise ControllerError(f"port {port} on {host} was taken before the view could bind it "
                                  f"(viser got {got}); pick another port")
        self.server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.server.scene.set_up_direction("+z")
        self.mj = ViserMujocoScene(self.server, self.model, num_envs=1)
        # software WebGL (no GPU) renders the environment map's light dimly: add plain lights
        self.server.scene.configure_environment_map(hdri=None, environment_intensity=0.0)
        self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.server.scene.add_light_ambient("/light/ambient", intensity=0.6)
        self.server.scene.add_light_directional("/light/sun", intensity=1.6, wxyz=(0.88, 0.28, -0.36, 0.0))
        self.mj.camera_tracking_enabled = False
        self.server.initial_camera.position = (2.0 * scale, -3.0 * scale, 1.2 * scale)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.8 * scale)
        self.reactor = self.server.scene.add_line_segments(
            "/reactor", np.zeros((len(self.bones), 2, 3), np.float32), colors=(220, 60, 50), thickness=0.012)
        self.reactor.visible = False
        g = self.server.gui
        self.state_md = g.add_markdown("## waiting for the session")
        self.show_robot = g.add_checkbox("show robot", True)
        self.show_robot.on_update(lambda _: self._robot_visible(self.show_robot.value))
        self.counts_md = g.add_markdown("")
        self.hist: deque = deque(maxlen=HISTORY)
        empty = (np.zeros(1),)
        self.plots = {
            "latency": g.add_uplot(empty * 2, (viser.uplot.Series(label="t [s]"),
                                               viser.uplot.Series(label="latency [ms]", stroke="#2a7")),
                                   title="latency: actor frame in -> command [ms]", aspect=2.2, scales=_TIME_X),
            "stages": g.add_uplot(empty * (1 + len(STAGES)), (viser.uplot.Series(label="t [s]"), *(
                viser.uplot.Series(label=s, stroke=c) for s, c in zip(STAGES, (
                    "#999", "#c3a", "#36c", "#6a0", "#e80", "#0aa", "#000"), strict=True))),
                                  title="stage times [ms]", aspect=2.2, scales=_TIME_X),
            "clamps": g.add_uplot(empty * (1 + len(CLAMPS)), (viser.uplot.Series(label="t [s]"), *(
                viser.uplot.Series(label=s, stroke=c) for s, c in zip(CLAMPS, ("#36c", "#c3a", "#e00"),
                                                                      strict=True))),
                                  title="safety clamps (counts so far)", aspect=2.2, scales=_TIME_X),
        }
        self.estop: str | None = None
        self.ended: str | None = None
        self.events: deque = deque(maxlen=6)
        self.latest: dict | None = None
        self.received = 0
        self._framed = False
        self.server.on_client_connect(lambda client: self._frame(self.latest) if self.latest else None)

    def run(self, q) -> None:
        last_scene = last_plot = 0.0
        linger_until = None
        while linger_until is None or time.monotonic() < linger_until:
            try:
                items = [q.get(timeout=0.05)]
            except queue.Empty:
                items = []
            except (EOFError, OSError):  # the session's process went away
                return
            while True:
                try:
                    items.append(q.get_nowait())
                except (queue.Empty, EOFError, OSError):
                    break
            for it in items:
                if it[0] == "tick":
                    self.latest = it[1]
                    self.hist.append(it[1])
                    self.received += 1
                elif it[0] == "event":
                    self._event(*it[1:])
                elif it[0] == "end":
                    self.ended = self.ended or "ended"
                    linger_until = time.monotonic() + float(it[1])
            now = time.monotonic()
            if self.latest is not None and now - last_scene >= 1.0 / SCENE_HZ:
                self._scene(self.latest)
                last_scene = now
            if (items or self.ended) and now - last_plot >= 1.0 / PLOT_HZ:
                self._panel()
                last_plot = now
        self._panel()
        self.server.stop()

    def _frame(self, r: dict) -> None:
        """Point the camera at the robot and the actor, from a distance that fits their size."""
        root = np.asarray(r["root"][:3], float)
        other = np.asarray(r["actor"][0], float) if r["actor"] is not None else root
        center = 0.5 * (root + other)
        size = max(1.7 * self.scale, np.linalg.norm(other[:2] - root[:2]))
        center[2] = 0.5 * 1.7 * self.scale
        pos = center + size * np.array([0.9, -1.5, 0.45])
        self.server.initial_camera.position, self.server.initial_camera.look_at = pos, center
        for client in self.server.get_clients().values():
            client.camera.position, client.camera.look_at = pos, center
        self._framed = True

    def _robot_visible(self, on: bool) -> None:
        for mg in self.mj._mesh_groups:  # the robot's bodies (the actor's bones are mocap bodies)
            if mg.mocap_ids is None:
                mg.handle.visible = on
        if self.latest is not None:
            self._scene(self.latest)

    def _event(self, t, what, info) -> None:
        if what == "estop":
            self.estop = str(info.get("reason", "e-stop"))
        if what == "stopped":
            self.ended = f"stopped: {info.get('reason')}"
        if what != "start":
            self.events.append(f"{t:7.2f} s  {what}" + (f" ({info.get('reason')})" if "reason" in info else ""))

    def _scene(self, r: dict) -> None:
        d, m = self.data, self.model
        d.qpos[:] = m.qpos0
        d.qpos[0:3], d.qpos[3:7] = r["root"][:3], r["root"][3:]
        d.qpos[self.robot.qpos_index] = r["measured"] if r["measured"] is not None else r["q"]
        if r["actor"] is not None and self.scene.has_actor:
            d.mocap_pos[:], d.mocap_quat[:] = self.scene.actor_mocap(r["actor"].astype(float))
        mujoco.mj_kinematics(m, d)
        if not self._framed:
            self._frame(r)
        self.mj.update_from_mjdata(d)
        if r["reactor"] is not None:
            j = place_actor(r["reactor"][None].astype(float), self.scale)[0]
            self.reactor.points = np.stack([j[self.bones[:, 1]], j[self.bones[:, 0]]], 1).astype(np.float32)
            self.reactor.visible = True

    def _panel(self) -> None:
        r = self.latest
        if r is not None:
            mode = "e-stop" if self.estop else r["mode"]
            color = {"running": "green", "holding": "orange", "e-stop": "red"}[mode]
            lat = r["latency"]
            self.state_md.content = (
                f"## <span style='color:{color}'>{mode.upper()}</span>\n"
                f"watchdog **{r['watchdog']}**" + (f" · e-stop: {self.estop}" if self.estop else "")
                + (f" · session {self.ended}" if self.ended else "") + "\n\n"
                f"t {r['t']:.1f} s · commands {r['commands']} · deadline misses "
                f"{r['misses'] if r['misses'] >= 0 else '-'} · "
                f"latency {'-' if lat is None else f'{lat * 1e3:.1f} ms'}")
            self.counts_md.content = "  \n".join(self.events)
        if not self.hist:
            return
        h = list(self.hist)
        t = np.array([x["t"] for x in h])
        lat = [(x["t"], x["latency"] * 1e3) for x in h if x["latency"] is not None]
        if lat:  # (holds and blends answer no actor frame: no latency)
            self.plots["latency"].data = tuple(np.array(c) for c in zip(*lat, strict=True))
        self.plots["stages"].data = (t, *(np.array([x["stages"].get(s, 0.0) * 1e3 for x in h])
                                          for s in STAGES))
        self.plots["clamps"].data = (t, *(np.array([x["clamps"].get(c, 0) for x in h], float) for c in CLAMPS))


def play_recording(recording, view: LiveView, speed: float = 1.0, clock=time.monotonic,
                   sleep=time.sleep) -> int:
    """Feed a session recording to the view at the pace it was recorded (`speed` times
    faster); returns the commands shown."""

    rec = recording
    scale = float(rec.header.get("root_scale", 1.0))
    actor = place_actor(rec.actor, scale) if len(rec.actor) else None
    a_idx = (np.clip(np.searchsorted(rec.actor_t, rec.q_t, side="right") - 1, 0, len(rec.actor) - 1)
             if actor is not None else None)
    reactor_at = {int(k): j for j, k in enumerate(rec.reactor_index)}
    estops = [e["t"] for e in rec.events if e.get("what") == "estop"]
    events = sorted(rec.events, key=lambda e: e["t"])
    ev = 0
    t0 = clock()
    for n in range(len(rec.q)):
        t = float(rec.q_t[n])
        wait = t0 + t / speed - clock()
        if wait > 0:
            sleep(wait)
        while ev < len(events) and events[ev]["t"] <= t:
            e = events[ev]
            view.event(e["t"], e["what"], {k: v for k, v in e.items() if k not in ("kind", "t", "what")})
            ev += 1
        j = reactor_at.get(int(rec.q_index[n]))
        view.observe(Telemetry(
            t=t, index=None if rec.q_index[n] < 0 else int(rec.q_index[n]), q=rec.q[n], measured=None,
            root=rec.root[n], actor=None if a_idx is None else actor[a_idx[n]],
            actor_pose=None if a_idx is None else rec.actor[a_idx[n]],
            reactor_pose=None if j is None else rec.reactor[j], latency=rec.latency[n],
            stages={k: v / 1e3 for k, v in rec.stages[n].items()}, clamps=rec.clamps[n],
            watchdog=rec.state[n], mode=mode_of(rec.state[n], bool(estops) and t >= min(estops)),
            commands=n + 1, deadline_misses=-1))  # (not recorded)
    for e in events[ev:]:
        view.event(e["t"], e["what"], {k: v for k, v in e.items() if k not in ("kind", "t", "what")})
    return len(rec.q)
