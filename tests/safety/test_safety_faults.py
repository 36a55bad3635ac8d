"""Fault injection in the sim driver, kind by kind, scheduled from config and from tests."""

import math

import pytest
from pydantic import ValidationError

from rigd.drivers.base import DriverConnectionError
from rigd.drivers.sim.config import SimDriverConfig
from rigd.drivers.sim.driver import SimDriver
from rigd.drivers.sim.fault_config import FaultSpec
from rigd.config import ConfigError, load

DT = 0.01


def sim(*faults, h0=(10.0, 5.0)):
    cfg = SimDriverConfig(tanks=[{"h0": h0[0]}, {"h0": h0[1]}], coupling={"mode": "off"},
                          faults=[FaultSpec(**f) for f in faults])
    d = SimDriver(cfg, 2)
    d.open()
    return d


def run(d, ticks, u=(2.92, 2.06), k0=0):
    out = []
    for k in range(k0, k0 + ticks):
        t = k * DT
        r = d.read(t)
        d.write(t, list(u))
        out.append((t, r, list(d.plant.cmd)))
    return out


def test_no_fault_reading_is_fresh_and_unflagged():
    (_, r, _), = run(sim(), 1)
    assert r.t == 0.0 and not r.stale and r.levels == [10.0, 5.0]


@pytest.mark.parametrize("fault, check", [
    (dict(kind="off"), lambda r, y: math.isnan(r.levels[0]) and r.stale[0]),
    (dict(kind="stuck", value=3.0), lambda r, y: r.levels[0] == 3.0 and not r.stale[0]),
    (dict(kind="garbage", low=40.0, high=50.0), lambda r, y: 40.0 <= r.levels[0] <= 50.0),
    (dict(kind="wrong", bias=1.0, scale=2.0),
     lambda r, y: r.levels[0] == pytest.approx(2.0 * y + 1.0)),
])
def test_sensor_value_faults(fault, check):
    clean = run(sim(), 120)
    faulty = run(sim(dict(target="sensor1", at_s=1.0, for_s=0.1, **fault)), 120)
    for (t, r, _), (_, rc, _) in zip(faulty, clean):
        inside = 1.0 <= t < 1.1 - 1e-9
        if inside:
            assert check(r, rc.levels[0]), (t, r)
        else:
            assert r.levels[0] == rc.levels[0]
        assert r.levels[1] == rc.levels[1]  # the other sensor is untouched


def test_sensor_slow_delayed_intermittent_report_honest_sample_times():
    d = sim(dict(target="sensor1", kind="slow", rate_hz=4.0, at_s=0.0))
    times = [r.t for _, r, _ in run(d, 60)]
    assert times[:26] == [0.0] * 25 + [0.25]  # held 0.25 s, stamped when taken
    d = sim(dict(target="sensor2", kind="delayed", delay_s=0.2, at_s=1.0))
    rows, clean = run(d, 150), run(sim(), 150)
    r = rows[130][1]  # t = 1.3: sensor 2 shows its value of t = 1.1
    assert r.t == pytest.approx(1.1) and r.levels[1] == clean[110][1].levels[1]
    assert rows[90][1].levels[1] == clean[90][1].levels[1]  # before onset: live
    d = sim(dict(target="sensor1", kind="intermittent", period_s=0.4, duty=0.5, at_s=0.0))
    rows = run(d, 40)
    assert not rows[10][1].stale[0] and rows[30][1].stale[0]  # up 0-0.2 s, down 0.2-0.4 s
    assert rows[30][1].t == pytest.approx(0.19)


@pytest.mark.parametrize("fault, applied", [
    (dict(kind="off"), lambda u, k: u == 0.0),
    (dict(kind="stuck", value=12.0), lambda u, k: u == 12.0),
    (dict(kind="wrong", scale=0.5, bias=1.0), lambda u, k: u == pytest.approx(2.46)),
    (dict(kind="garbage"), lambda u, k: 0.0 <= u <= 12.0),
    (dict(kind="failure"), lambda u, k: u == 0.0),
])
def test_pump_faults_change_what_the_plant_gets(fault, applied):
    rows = run(sim(dict(target="pump1", at_s=0.5, **fault)), 100)
    for k, (t, _, cmd) in enumerate(rows):
        if t >= 0.5:
            assert applied(cmd[0], k), (t, cmd)
        else:
            assert cmd[0] == 2.92
        assert cmd[1] == 2.06


def test_pump_delayed_and_slow():
    d = sim(dict(target="pump1", kind="delayed", delay_s=0.1, at_s=0.0))
    for k in range(30):
        d.read(k * DT)
        d.write(k * DT, [float(k), 0.0])
    assert d.plant.cmd[0] == 12.0 or d.plant.cmd[0] == pytest.approx(19.0)  # clamped at u_max
    d = sim(dict(target="pump1", kind="delayed", delay_s=0.1, at_s=0.0))
    for k in range(8):
        d.read(k * DT)
        d.write(k * DT, [0.5 * k, 0.0])
    assert d.plant.cmd[0] == 0.0  # t = 0.07: still the command of t = 0
    d = sim(dict(target="pump1", kind="slow", rate_hz=2.0, at_s=0.0))
    for k in range(30):
        d.read(k * DT)
        d.write(k * DT, [0.1 * k, 0.0])
    assert d.plant.cmd[0] == 0.0  # the pump took its set-point at t = 0 and holds it 0.5 s


def test_link_drop_raises_then_heals_and_safe_state_still_works():
    d = sim(dict(target="link", kind="drop", at_s=0.1, for_s=0.1))
    run(d, 10)
    with pytest.raises(DriverConnectionError, match="link dropped"):
        d.read(0.1)
    d.safe_state()  # never raises, even with the link down
    assert d.commanded == [0.0, 0.0]
    assert d.read(0.25).levels[0] > 0.0


def test_leak_drains_the_tank_and_closes_again():
    base = run(sim(), 300, u=(2.92, 2.06))[-1][1].levels[0]
    d = sim(dict(target="tank1", kind="leak", leak_k=0.5, at_s=0.5, for_s=1.0))
    leaky = run(d, 300, u=(2.92, 2.06))
    assert leaky[-1][1].levels[0] < base - 0.5
    assert d.plant.params.k_odd == (-0.1795, -0.1795)  # restored after the window


def test_faults_added_from_a_test_mid_run():
    d = sim()
    run(d, 10)
    d.faults.add(FaultSpec(target="sensor2", kind="stuck", value=7.0, at_s=0.2, for_s=0.05))
    rows = run(d, 20, k0=10)
    assert [r.levels[1] for t, r, _ in rows if 0.2 <= t < 0.25 - 1e-9] == [7.0] * 5
    assert rows[-1][1].levels[1] != 7.0


@pytest.mark.parametrize("entry, msg", [
    ('{target="link", kind="stuck", at_s=1}', "link cannot have kind 'stuck'"),
    ('{target="pump1", kind="failure", at_s=1, for_s=2}', "permanent"),
    ('{target="sensor1", kind="off"}', "at_s"),
    ('{target="sensor3", kind="off", at_s=1}', "target"),
    ('{target="sensor1", kind="off", at_s=-1}', "greater than or equal to 0"),
    ('{target="sensor1", kind="garbage", at_s=1, low=5, high=1}', "garbage range"),
    ('{target="sensor1", kind="off", at_s=1, colour="red"}', "unknown key"),
])
def test_bad_fault_configs_name_the_field(entry, msg):
    with pytest.raises(ConfigError) as e:
        load(None, [f"driver.faults=[{entry}]"])
    text = str(e.value)
    assert "driver.faults[0]" in text and msg in text, text


def test_fault_on_a_missing_tank_is_refused():
    with pytest.raises(ConfigError, match=r"driver.faults\[0\] targets pump2, but rig.tanks is 1"):
        load(None, ["rig.tanks=1", 'driver.faults=[{target="pump2", kind="off", at_s=0}]'])
    with pytest.raises(ValueError, match="rig has 1 tank"):  # built by hand, past the config
        SimDriver(SimDriverConfig(faults=[FaultSpec(target="pump2", kind="off", at_s=0)]), 1)


def test_fault_spec_rejects_nan():
    with pytest.raises(ValidationError):
        FaultSpec(target="sensor1", kind="off", at_s=math.nan)
