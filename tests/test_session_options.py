"""A session's options: small frozen groups, checked once where they are made (from the
command's flags), so a session that cannot run is refused before anything opens."""

import dataclasses

import pytest

from controller import session_options as so
from controller.cli import build_parser, main
from controller.errors import ControllerError


def test_the_groups_are_frozen_and_keys_become_a_tuple():
    o = so.SessionOptions(so.SourceOptions("a.h5", keys=["k1", "k2"]))
    assert o.source.keys == ("k1", "k2") and o.sinks.names == ("sim",) and o.model.worker
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.robot = "op3"
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.outputs.video.every = 2


@pytest.mark.parametrize("make, match", [
    (lambda: so.SinkOptions(("sim", "screen")), r"unknown sink\(s\) \['screen'\]; sinks are: sim, dynamixel"),
    (lambda: so.SinkOptions(()), "unknown sink"),
    (lambda: so.SinkOptions(("dynamixel",)), "--sink dynamixel needs --port"),
    (lambda: so.SinkOptions(sim_hz=0.0), "sim_hz must be > 0"),
    (lambda: so.SinkOptions(sim_mode="floating"), "--sim-mode 'floating': use one of free, pinned"),
    (lambda: so.RetargetOptions(legs="walk"), "--legs 'walk': use one of follow, stand, robot"),
    (lambda: so.BusOptions(hz=-1.0), "hz must be > 0, not -1.0"),
    (lambda: so.BusOptions(baud=0), "baud must be > 0"),
    (lambda: so.VideoOptions("v.mp4", every=0), "every must be a whole number >= 1, not 0"),
    (lambda: so.VideoOptions(width=0), "width must be > 0"),
    (lambda: so.OutputOptions(view_linger=-1.0), "--view-linger must be >= 0"),
    (lambda: so.RunOptions(rt_priority=100), r"rt_priority 100: use 1\.\.99"),
    (lambda: so.SourceOptions(""), "name a stream or a clip"),
    (lambda: so.SessionOptions(so.SourceOptions("a.h5"), sinks=so.SinkOptions(("dynamixel",), bus=so.BusOptions("/dev/x")),
                            run=so.RunOptions(virtual_time=True)), "a real servo bus runs in real time; drop --fast"),
    (lambda: so.SessionOptions(so.SourceOptions("a.h5"), sinks=so.SinkOptions(("virtual",)),
                            run=so.RunOptions(virtual_time=True)), "virtual servo chain runs in real time"),
])
def test_a_session_that_cannot_run_is_refused_when_its_options_are_made(make, match):
    with pytest.raises(ControllerError, match=match):
        make()


def test_reactor_run_maps_every_flag_onto_its_group():
    from controller.cli.run import session_options

    args = build_parser().parse_args([
        "run", "--source", "clip.h5", "--robot", "op3", "--sink", "sim, dynamixel,ros2", "--port", "/dev/ttyUSB3",
        "--baud", "1000000", "--bus-hz", "100", "--takeover", "--model", "ckpt", "--seed", "7",
        "--no-model-process", "--rt-priority", "20", "--key", "a", "--key", "b", "--loop", "--seconds", "12",
        "--record", "r.jsonl", "--video", "v.mp4", "--keys", "--max-velocity", "3", "--max-acceleration", "30",
        "--watchdog-ms", "150", "--view", "8080", "--view-linger", "2", "--rrd", "s.rrd", "--ros2-domain", "5",
        "--sim-mode", "free", "--legs", "stand"])
    o = session_options(args)
    assert o.source == so.SourceOptions("clip.h5", keys=("a", "b"), loop=True)
    assert o.robot == "op3" and (o.model.path, o.model.seed, o.model.worker) == ("ckpt", 7, False)
    assert o.sinks.names == ("sim", "dynamixel", "ros2") and o.sinks.sim_mode == "free"
    assert o.retarget == so.RetargetOptions(legs="stand")
    assert o.sinks.bus == so.BusOptions("/dev/ttyUSB3", baud=1_000_000, hz=100.0, takeover=True)
    s = o.safety
    assert (s.caps.max_velocity, s.caps.max_acceleration, s.watchdog.timeout, s.keyboard) == (3.0, 30.0, 0.15, True)
    assert o.outputs == so.OutputOptions(record="r.jsonl", video=so.VideoOptions("v.mp4"), rrd="s.rrd", view="8080",
                                      view_linger=2.0)
    assert o.run == so.RunOptions(virtual_time=False, max_seconds=12.0, rt_priority=20, progress=True)
    assert o.ros2.domain == 5


def test_the_option_values_are_those_of_the_simulation_and_the_balancer():
    from retarget.balance import LEGS, ROBOT_LEGS
    from sim.simulate import MODES

    assert set(so.SIM_MODES) == set(MODES) and so.LEGS == (*LEGS, ROBOT_LEGS)


def test_reactor_run_refuses_a_bus_without_a_port_before_opening_anything(capsys, tmp_path):
    rc = main(["run", "--source", str(tmp_path / "none.h5"), "--sink", "dynamixel"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--sink dynamixel needs --port" in err and "no such clip" not in err
    rc = main(["run", "--source", str(tmp_path / "none.h5"), "--sink", "virtual", "--fast"])
    assert rc == 2 and "drop --fast" in capsys.readouterr().err
