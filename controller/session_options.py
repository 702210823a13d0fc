"""What a session is made of, one small frozen group per stage, each checked when it is
made: a command builds them from its flags (controller/cli/loop_options.py), so a bad
value or a combination that cannot run is refused before anything opens.

    SessionOptions(
        source=SourceOptions("udp://127.0.0.1:9000"),      # the actor: where, which clips
        robot="op3",
        model=ModelOptions(),                              # which weights, where they run
        retarget=RetargetOptions(legs="stand"),            # balanced legs (default: the robot's)
        sinks=SinkOptions(("dynamixel",), bus=BusOptions(port="/dev/ttyUSB0")),
        safety=SafetyOptions(),                            # caps, watchdog, e-stop keys
        outputs=OutputOptions(record="s.jsonl"),           # recording, video, rerun, live view
        run=RunOptions(max_seconds=60.0),                  # virtual time, time limit, priority
        ros2=None)                                         # a ros2: source's or sink's DDS

Hooks that are not options (a model built in this process, a source opened by a
benchmark, a callback on the loop) are arguments of controller.session.run_session.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from controller.errors import ControllerError
from controller.realtime import MAX_PRIORITY
from controller.safety import SafetyConfig
from controller.watchdog import WatchdogConfig

SINKS = ("sim", "dynamixel", "virtual", "ros2")
SIM_MODES = ("free", "pinned")  # sim.simulate.MODES
LEGS = ("follow", "stand", "robot")  # retarget.balance.LEGS and ROBOT_LEGS (the body map's own)


def _positive(group: str, **values: float) -> None:
    for name, v in values.items():
        if not v > 0:
            raise ControllerError(f"{group}: {name} must be > 0, not {v!r}")


@dataclass(frozen=True)
class SourceOptions:
    spec: str  # --source: udp://, ros2:/, vmc://, bvh://, camera:, video: or a clip file
    keys: tuple[str, ...] | None = None  # HDF5 clip keys to replay in order (None: the first)
    loop: bool = False  # replay the clip in a loop
    skeleton: object = None  # the actor's marrs Skeleton, to draw it and name its TF (None: ReGenNet's)

    def __post_init__(self):
        if not isinstance(self.spec, str) or not self.spec:
            raise ControllerError(f"the actor source {self.spec!r}: name a stream or a clip (--source)")
        if self.keys is not None:
            object.__setattr__(self, "keys", tuple(self.keys))


@dataclass(frozen=True)
class ModelOptions:
    path: str | None = None  # checkpoint folder (None: the shipped weights)
    seed: int = 0  # sampling seed
    worker: bool = True  # in a worker process (False: inside the loop's ticks)


@dataclass(frozen=True)
class RetargetOptions:
    """The loop's one retarget stage, which feeds every sink (simulation and bus alike)."""

    legs: str | None = "robot"  # balanced IK: "follow" | "stand" | "robot" (its body map's); None: unbalanced

    def __post_init__(self):
        if self.legs is not None and self.legs not in LEGS:
            raise ControllerError(f"--legs {self.legs!r}: use one of {', '.join(LEGS)}")


@dataclass(frozen=True)
class BusOptions:
    """The servo bus of the dynamixel and virtual sinks."""

    port: str | None = None  # serial port of the real bus
    baud: int = 2_000_000
    hz: float = 125.0  # bus cycle rate
    takeover: bool = False  # configure servos whose torque is already on (a live robot)

    def __post_init__(self):
        _positive("the servo bus", baud=self.baud, hz=self.hz)


@dataclass(frozen=True)
class SinkOptions:
    names: tuple[str, ...] = ("sim",)  # of SINKS
    sim_hz: float = 125.0  # the simulation's control rate
    # the simulated robot: "free" (on its own feet; a fall stops the session) | "pinned";
    # None: free for a robot whose body map names feet (sim.simulate.default_mode)
    sim_mode: str | None = None
    bus: BusOptions = field(default_factory=BusOptions)

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(self.names))
        bad = [s for s in self.names if s not in SINKS]
        if bad or not self.names:
            raise ControllerError(f"unknown sink(s) {bad}; sinks are: {', '.join(SINKS)}")
        if "dynamixel" in self.names and not self.bus.port:
            raise ControllerError("--sink dynamixel needs --port (e.g. /dev/ttyUSB0)")
        _positive("the sim sink", sim_hz=self.sim_hz)
        if self.sim_mode is not None and self.sim_mode not in SIM_MODES:
            raise ControllerError(f"--sim-mode {self.sim_mode!r}: use one of {', '.join(SIM_MODES)}")


@dataclass(frozen=True)
class SafetyOptions:
    caps: SafetyConfig = field(default_factory=SafetyConfig)  # the safety filter's joint caps
    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    keyboard: bool = False  # read e-stop keys from the terminal


@dataclass(frozen=True)
class VideoOptions:
    path: str | None = None  # write a video of the simulated robot here (None: none)
    every: int = 1  # render every n-th loop frame
    fast: bool = False  # small shadow map, no multisampling
    width: int = 640  # also the size of the scene's offscreen buffer
    height: int = 480

    def __post_init__(self):
        if not isinstance(self.every, int) or self.every < 1:
            raise ControllerError(f"the video: every must be a whole number >= 1, not {self.every!r}")
        _positive("the video", width=self.width, height=self.height)


@dataclass(frozen=True)
class OutputOptions:
    """What the session leaves and shows besides its commands."""

    record: str | None = None  # the session recording (.jsonl)
    video: VideoOptions = field(default_factory=VideoOptions)
    rrd: str | None = None  # a rerun recording, made from the session recording after the loop
    view: str | None = None  # [HOST:]PORT of the live web view (controller/sinks/view.py)
    view_linger: float = 0.0  # keep serving the final state this long after the loop [s]

    def __post_init__(self):
        if not self.view_linger >= 0:
            raise ControllerError(f"--view-linger must be >= 0 s, not {self.view_linger!r}")


@dataclass(frozen=True)
class RunOptions:
    virtual_time: bool = False  # --fast: waits skipped (replays only)
    max_seconds: float | None = None  # stop after this much loop time
    rt_priority: int = 0  # SCHED_FIFO priority of the loop's threads (the worker's is one less); 0 = off
    progress: bool = False  # a bar of the actor frames answered on stderr (controller/progress.py)

    def __post_init__(self):
        if not (isinstance(self.rt_priority, int) and 0 <= self.rt_priority <= MAX_PRIORITY):
            raise ControllerError(f"rt_priority {self.rt_priority!r}: use 1..{MAX_PRIORITY} (0 = off)")


@dataclass(frozen=True)
class SessionOptions:
    source: SourceOptions
    robot: str = "humanoid"
    model: ModelOptions = field(default_factory=ModelOptions)
    retarget: RetargetOptions = field(default_factory=RetargetOptions)
    sinks: SinkOptions = field(default_factory=SinkOptions)
    safety: SafetyOptions = field(default_factory=SafetyOptions)
    outputs: OutputOptions = field(default_factory=OutputOptions)
    run: RunOptions = field(default_factory=RunOptions)
    ros2: object = None  # controller.ros2.Ros2Options for --sink ros2 and a ros2: source (None: defaults)

    def __post_init__(self):
        if self.run.virtual_time and "dynamixel" in self.sinks.names:
            raise ControllerError("a real servo bus runs in real time; drop --fast")
        if self.run.virtual_time and "virtual" in self.sinks.names:
            raise ControllerError("the virtual servo chain runs in real time; drop --fast")
