"""The virtual chain backed by a real MuJoCo model: present positions are the
simulated joints, goals drive its position actuators."""

import math
import time

import mujoco
import numpy as np
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from dynamixel.control_table import Reg, load_control_table
from sim.dxl import VirtualBus, VirtualChain
from sim.dxl.backend import JointMount, MujocoBackend

XML = """
<mujoco>
  <option timestep="0.002" gravity="0 0 0"/>
  <worldbody>
    <body name="a">
      <joint name="shoulder" type="hinge" axis="0 1 0" damping="1.084" armature="0.045"/>
      <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" mass="0.1"/>
      <body name="b" pos="0.1 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" damping="1.084" armature="0.045"/>
        <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" mass="0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="shoulder" kp="21.1" forcerange="-5 5"/>
    <position joint="elbow" kp="21.1" forcerange="-5 5"/>
  </actuator>
</mujoco>
"""

T = load_control_table()


def test_mujoco_backed_chain_tracks_goals_through_the_sdk():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mounts = {1: JointMount("shoulder"), 2: JointMount("elbow", direction=-1, zero_offset=0.1)}
    chain = VirtualChain([1, 2], backend=MujocoBackend(model, data, mounts), return_delay=0)
    goal_pos, tick = T[Reg.GOAL_POSITION], 2 * math.pi / T.ticks_per_revolution
    with VirtualBus(chain) as link:
        port, ph = PortHandler(link.path), PacketHandler(2.0)
        assert port.openPort()
        for i in (1, 2):
            assert ph.write1ByteTxRx(port, i, T[Reg.TORQUE_ENABLE].address, 1) == (COMM_SUCCESS, 0)
        assert ph.write4ByteTxRx(port, 1, goal_pos.address, 2048 + 256)[1] == 0  # +22.5 deg
        assert ph.write4ByteTxRx(port, 2, goal_pos.address, 2048 - 256)[1] == 0
        deadline, settled = time.perf_counter() + 3.0, 0
        while time.perf_counter() < deadline and settled < 5:
            p1 = ph.read4ByteTxRx(port, 1, T[Reg.PRESENT_POSITION].address)[0]
            settled = settled + 1 if abs(p1 - 2304) <= 10 else 0
            time.sleep(0.02)
        p2 = ph.read4ByteTxRx(port, 2, T[Reg.PRESENT_POSITION].address)[0]
        port.closePort()
    assert settled == 5, p1
    assert abs(p2 - (2048 - 256)) <= 12
    # present positions are the simulated joints (read after the link stopped stepping):
    # shoulder q = shaft angle; elbow q = -1 * shaft + 0.1 rad
    s1, s2 = (chain.servos[i].get(Reg.PRESENT_POSITION) for i in (1, 2))
    assert data.time > 0
    assert np.isclose(data.qpos[0], (s1 - 2048) * tick, atol=tick)
    assert np.isclose(data.qpos[1], -(s2 - 2048) * tick + 0.1, atol=tick)
