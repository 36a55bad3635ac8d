"""The sim plant's integrator, RK4 written once (plant.RK4): its trajectories are the bits of
34a70f5's plant (its per-list RK4 and its two fast paths) in every regime (one tank or two, the
orifice or the paths before and after they open, pump lag, the deadband, dry and spilling
tanks), compiled and pure; and it is fourth order."""

from __future__ import annotations

import pytest

from rigd.drivers.sim.plant import Plant, PlantParams

from conftest import run_both_ways
from support.plant_cases import CASES

# 34a70f5's plant on CASES (RIGD_PURE=1): the SHA-256 of the 60 states as float.hex, the last
GOLD = {
    'one tank': (
        'd575653ef714e71b1f5beb8b190b85e5a7118f0871fd98f5229303eaaae82a8c',
        ['0x1.16c79445a5936p+2', '0x0.0p+0', '0x0.0p+0']),
    'two tanks, the orifice opening at 0.5 s': (
        'f5ecdad070eefe77bf092312d4ccf0a9414a2e5b94acefb46913c21ed74d50fb',
        ['0x1.82c50f7fb2cb0p+3', '0x1.fd1444ab8bd04p+1', '0x0.0p+0', '0x0.0p+0', '0x0.0p+0',
         '0x1.0cccccccccccdp+2']),
    'the orifice with pump lag': (
        '87b34e062eb6de2c9b9f141595359a178e30b32dae124fb9552019ba126a5d8e',
        ['0x1.226a90d0b11adp+3', '0x1.39034147de8fcp+3', '0x0.0p+0', '0x0.0p+0',
         '0x1.20d907ad02e89p+2', '0x1.4f674cbb8414ap+2']),
    'the paths opening at 0.3 s': (
        '86a948c0ab68a946518f5f3385ff9023157bb42e18f5c77e1ba20b8b8aac2d8f',
        ['0x1.50cf59d98ef56p+2', '0x1.bf7fb03e5531ap+2', '0x1.9a570e7e2d533p-2',
         '0x1.ca2d40613bfc1p-2', '0x0.0p+0', '0x1.0cccccccccccdp+2']),
    'the paths with pump lag': (
        '9579cfcc841130bbb1544b8efd8179c56cefe38c3d5d8cf9d7978b2db45a4d0b',
        ['0x1.40e616a9c330ep+2', '0x1.adbfaaddeffb0p+2', '0x1.964f7dbc30ca7p-2',
         '0x1.dce7676e1f674p-2', '0x1.2957d7ad70647p+2', '0x1.43a6a5dcf9d97p+2']),
    'one tank with pump lag': (
        'e7b325392955df86e31e7676e0ee49ae2ce65ba758a7d4bf8bc06acc42c68f66',
        ['0x1.54860e672af06p+1', '0x0.0p+0', '0x1.b1b31ad23244ep+1']),
    'dry and spilling, deadband': (
        '6d65ce18f3654478850d1519cab6cb1b4960b9ae9d4e36a818a73236eb112d4c',
        ['0x1.fe964a0a3d917p+3', '0x1.e181a0c26d264p+3', '0x0.0p+0', '0x0.0p+0', '0x0.0p+0',
         '0x1.0cccccccccccdp+2']),
}


SCRIPT = "import json\nfrom tests.support.plant_cases import CASES, trajectory\n" \
    "print(json.dumps({name: trajectory(kw) for name, kw in CASES.items()}))"


@pytest.mark.parametrize("pure", [False, True], ids=["compiled", "pure"])
def test_the_plants_trajectories_are_the_baselines_bits(pure, compiled_tick):
    assert GOLD.keys() == CASES.keys()
    got = run_both_ways(SCRIPT, pure, timeout=120)
    for name, (sha, end) in GOLD.items():
        assert got[name]["end"] == end, name
        assert got[name]["sha256"] == sha, name


def test_rk4_is_fourth_order():
    """Halving the sub-step cuts the error about 16-fold (Torricelli and the orifice: smooth
    while the levels stay apart and above 0)."""
    def level(step: float) -> float:
        pr = PlantParams(h0=(12.0, 3.0), coupling="orifice", max_step_s=step)
        plant = Plant(pr)
        plant.command([2.0, 0.5])
        plant.advance_to(2.0)
        return plant.h[0]

    ref = level(0.2 / 64)
    e1, e2 = abs(level(0.2) - ref), abs(level(0.1) - ref)
    assert 10.0 < e1 / e2 < 24.0


def test_a_third_tank_is_refused():
    with pytest.raises(ValueError, match="1 or 2 tanks"):
        Plant(PlantParams(k_odd=(-0.1,) * 3, k_even=(0.2,) * 3, h0=(1.0,) * 3))


def test_a_command_gives_one_value_per_tank():
    """The plant's state is C doubles: a command short of a value per tank is refused by name,
    one with more (a device that maps more pump channels) is taken up to its tanks."""
    plant = Plant(PlantParams(h0=(4.0, 2.0)))
    with pytest.raises(ValueError, match="1 value\\(s\\) for 2 tank\\(s\\)"):
        plant.command([1.0])
    plant.command([3.0, 20.0, 5.0])
    assert plant.cmd == [3.0, 12.0] and plant.h == [4.0, 2.0] and plant.c == [0.0, 0.0]
    plant.advance_to(0.5)
    assert plant.p == [3.0, 12.0] and plant.h[0] != 4.0


NOISE = r"""
import json, random
from rigd.drivers.sim.plant import Plant, PlantParams

out = {}
for name, kw in {"noise": dict(noise_std=0.05), "noise, offset": dict(noise_std=0.3,
                 offset=(0.5, -0.25)), "noise, offset, quant": dict(noise_std=0.2,
                 offset=(0.1, 0.0), quant=0.05), "one tank": dict(noise_std=0.1, k_odd=(-0.18,),
                 k_even=(0.19,), h0=(2.0,), offset=(0.0,))}.items():
    pr = PlantParams(seed=7, **kw)
    plant, ref = Plant(pr), random.Random(7)  # the sensors' draws, as 34a70f5 took them
    diff = 0
    for k in range(1, 20001):
        t = k * 0.01
        plant.command([6.0 + (k % 300) * 0.01] * pr.n)
        plant.advance_to(t)
        y = [v + ref.gauss(0.0, pr.noise_std) for v in plant.true_output(t)]
        if any(pr.offset):
            y = [v + o for v, o in zip(y, pr.offset)]
        if pr.quant > 0.0:
            y = [round(v / pr.quant) * pr.quant for v in y]
        diff += [v.hex() for v in plant.measure(t)] != [v.hex() for v in y]
    out[name] = diff
print(json.dumps(out))
"""


@pytest.mark.parametrize("pure", [False, True], ids=["compiled", "pure"])
def test_the_noisy_sensors_draw_the_baselines_bits(pure, compiled_tick):
    """measure() with noise (and offset, quantisation) is 34a70f5's formula on the same
    random.Random draws, to the bit, over 20,000 ticks a case: no reading differs."""
    assert run_both_ways(NOISE, pure, timeout=120) == {
        "noise": 0, "noise, offset": 0, "noise, offset, quant": 0, "one tank": 0}
