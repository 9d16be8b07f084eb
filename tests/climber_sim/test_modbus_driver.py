"""The Modbus driver against the rig: a real pymodbus TCP server on 127.0.0.1 whose datastore is an
emulated robot. The bridge over it equals the model under the same seal draws; every fault stops
the robot safely and is named."""
import socket
import time

import numpy as np
import pytest

from climber_sim.bridge import BridgePlant, DriverFault
from climber_sim.model import SimParams
from climber_sim.plant import ModelPlant
from climber_sim.register_map import shipped_map
from climber_sim.rig import Fault, Rig, RigConfig, write_rig_map
from helpers import wait_until

pytest.importorskip("pymodbus")
from climber_sim.modbus_driver import ModbusDriver  # noqa: E402

FAST = RigConfig(travel_s=0.01, vacuum_s=0.01)
CYLINDERS = ("lift_raise", "lift_lower", "swing_forward", "swing_back")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def rig_map(tmp_path):
    path = tmp_path / "rig.yaml"
    write_rig_map(shipped_map(), path, lift_s=0.3, swing_s=0.3, seal_s=0.1)
    return path


def start(rig_map, cfg=FAST, faults=(), timeout=0.5):
    from climber_sim.register_map import load_map
    port = free_port()
    rig = Rig(load_map(rig_map), port=port, cfg=cfg, faults=faults)
    rig.start()
    return rig, ModbusDriver(4, str(rig_map), port=port, timeout=timeout)


def same(a, b):
    (sa, oa), (sb, ob) = a, b
    for x, y in [(sa.lift, sb.lift), (sa.swing, sb.swing), (sa.contact, sb.contact),
                 (oa.moved, ob.moved), (oa.failure, ob.failure), (oa.power, ob.power),
                 (oa.ret, ob.ret), (oa.culprit, ob.culprit)]:
        np.testing.assert_array_equal(x, y)


@pytest.mark.slow
def test_the_bridge_over_modbus_equals_the_model_under_the_same_seal_draws(rig_map):
    p = SimParams(4, seal_failure=0.3)
    rig, drv = start(rig_map, RigConfig(travel_s=0.01, vacuum_s=0.01, seal_failure=0.3, seed=5))
    rng = np.random.default_rng(0)
    unsealed = 0
    try:
        for gen, first in [(0, 0), (0, 1), (3, 2)]:
            bridge, model = BridgePlant(p, drv), ModelPlant(p, 5)
            sb = bridge.reset(1, np.zeros(4, bool), gen, first)
            sm = model.reset(1, np.zeros(4, bool), gen, first)
            for _ in range(20):
                a = rng.integers(0, 9, (1, 4))
                (sb, ob), (sm, om) = bridge.step(sb, a), model.step(sm, a)
                same((sb, ob), (sm, om))
                unsealed += int((~sm.contact & ~sm.lift).sum())
    finally:
        drv.close()
        rig.stop()
    assert unsealed > 0  # the draws mattered: some feet were down and not sealed


def opposite_stance(t):
    """One diagonal pair lowers and pushes while the other lifts and swings forward."""
    a, b = (4, 8) if t % 2 == 0 else (8, 4)  # 4 = up + forward, 8 = down + back
    if t == 0:
        b = 0
    return np.array([[a, b, b, a]])


def test_the_body_and_its_distance_sensor_follow_the_gait(rig_map):
    p = SimParams(4)
    rig, drv = start(rig_map)
    try:
        bridge = BridgePlant(p, drv)
        s = bridge.reset(1, np.zeros(4, bool))
        d0 = drv.read_distance()
        moved = []
        for t in range(20):
            s, out = bridge.step(s, opposite_stance(t))
            moved.append(int(out.moved[0]))
    finally:
        drv.close()
        rig.stop()
    assert moved == [0] + [1] * 19
    assert drv.fault is None
    assert rig.robot.distance - RigConfig().start_m == pytest.approx(19 * 0.05, abs=1e-3)
    assert d0 == pytest.approx(RigConfig().start_m, abs=1e-3)


def test_a_step_waits_for_the_pistons(rig_map):
    """The driver waits for the end stops: a step that raises feet and swings takes at least
    the lift's and the swing's travel time (0.05 s each here)."""
    rig, drv = start(rig_map, RigConfig(travel_s=0.05, vacuum_s=0.02))
    try:
        bridge = BridgePlant(SimParams(4), drv)
        s = bridge.reset(1, np.zeros(4, bool))
        t0 = time.monotonic()
        s, out = bridge.step(s, opposite_stance(0))
        took = time.monotonic() - t0
    finally:
        drv.close()
        rig.stop()
    assert out.ret[0].tolist() == [True, False, False, True]
    assert 0.1 <= took < 1.0, took


def cylinder_coils_off(rig):
    coils = rig.robot.coils()
    return not any(coils[leg.coils[c]] for leg in rig.map.legs for c in CYLINDERS)


def vacuum_on(rig):
    coils = rig.robot.coils()
    return [coils[leg.coils["vacuum"]] for leg in rig.map.legs]


def run_until_fault(drv, steps=40):
    bridge = BridgePlant(SimParams(4), drv)
    s = bridge.reset(1, np.zeros(4, bool))
    for t in range(steps):
        s, _ = bridge.step(s, opposite_stance(t))
    raise AssertionError("no fault")


def test_a_jammed_cylinder_stops_the_robot_by_name_and_leaves_it_safe(rig_map):
    rig, drv = start(rig_map, faults=(Fault("jam", 4, 1),))  # R1's lift, from step 4
    try:
        with pytest.raises(DriverFault) as err:
            run_until_fault(drv)
        assert str(err.value) == "R1 lift did not reach its upper end stop within 0.3 s"
        assert cylinder_coils_off(rig)                  # valves to hold
        assert vacuum_on(rig) == [True, False, False, True]  # planted feet keep their vacuum
        with pytest.raises(DriverFault, match="stays stopped until it is told to reconnect"):
            drv.read_pistons()                          # no reconnecting by itself
        drv.reconnect()                                 # told to
        assert drv.fault is None and drv.read_distance() > 0
    finally:
        drv.close()
        rig.stop()


def test_the_server_stopping_mid_episode_is_a_named_fault(rig_map):
    rig, drv = start(rig_map, faults=(Fault("stop", 5),))
    try:
        with pytest.raises(DriverFault) as err:
            run_until_fault(drv)
        msg = str(err.value)
        assert msg.startswith(f"lost the connection to 127.0.0.1:{drv.port} unit 1 while "), msg
        wait_until(rig.stopped.is_set, 5.0, "the rig stopped")
        assert cylinder_coils_off(rig)  # what the terminal's watchdog does on a lost master
        assert vacuum_on(rig) == [True, False, False, True]  # as after step 3: L1, R2 planted
    finally:
        drv.close()
        rig.stop()


def test_a_response_slower_than_the_timeout_is_a_named_fault(rig_map):
    rig, drv = start(rig_map, faults=(Fault("slow", 4, 1.0),), timeout=0.2)
    try:
        t0 = time.monotonic()
        with pytest.raises(DriverFault) as err:
            run_until_fault(drv)
        assert time.monotonic() - t0 < 5.0
        assert f"no answer from 127.0.0.1:{drv.port} unit 1 within 0.2 s while writing " \
               f"holding registers 100-105 (rig key ..)" == str(err.value)
        wait_until(lambda: cylinder_coils_off(rig), 5.0, "the rig's valves to hold")
    finally:
        drv.close()
        rig.stop()


def test_a_garbage_pressure_reading_is_a_named_fault(rig_map):
    rig, drv = start(rig_map, faults=(Fault("garbage", 6, 2),))  # L2's pressure, from step 6
    try:
        with pytest.raises(DriverFault) as err:
            run_until_fault(drv)
        assert str(err.value) == ("L2 foot pressure register 2 read 65535 = 655.35 kPa, outside "
                                  "its valid range 0..95 kPa")
        assert cylinder_coils_off(rig)
        assert vacuum_on(rig) == [False, True, True, False]  # as after step 4: R1, L2 planted
    finally:
        drv.close()
        rig.stop()


def test_a_map_naming_a_register_the_server_lacks_is_refused_at_connect(rig_map, tmp_path):
    from climber_sim.register_map import load_map
    port = free_port()
    other = tmp_path / "other.yaml"
    write_rig_map(rig_map, other)
    other.write_text(other.read_text().replace("register: 4", "register: 7"))
    with Rig(load_map(rig_map), port=port, cfg=FAST):
        with pytest.raises(DriverFault) as err:
            ModbusDriver(4, str(other), port=port)
    assert str(err.value) == (f"the map's distance sensor (register 7) is not on the server at "
                              f"127.0.0.1:{port} unit 1: exception 2 (illegal data address)")


def test_no_server_is_a_named_fault():
    port = free_port()
    with pytest.raises(DriverFault, match=f"cannot connect to the Modbus TCP server at "
                                          f"127.0.0.1:{port}"):
        ModbusDriver(4, port=port)
