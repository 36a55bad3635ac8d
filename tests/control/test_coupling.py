"""The simulated rig's orifice (drivers/sim/orifice.py): its linearisation is the plant's, the
shipped coefficient is the calibration's, and the calibration does what it says."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from rigd.drivers.sim import orifice
from rigd.drivers.sim.config import SimCoupling
from rigd.drivers.sim.plant import Plant, PlantParams

ROOT = Path(__file__).resolve().parents[2]


def test_the_shipped_coefficient_is_the_calibrations():
    c = orifice.calibrate()
    assert c["k_o"] == min(c["fit"], c["bound"])
    shipped = tomllib.loads((ROOT / "config" / "sim.toml").read_text())["driver"]["coupling"]
    assert shipped["mode"] == SimCoupling().mode == "orifice"
    assert shipped["orifice_k"] == SimCoupling().orifice_k == round(c["k_o"], 4)


def test_the_linearisation_is_the_plants_small_signal_response():
    """From the operating point (10, 5) cm in equilibrium, a 0.05 V step of pump 1: tank 2's
    rise on the nonlinear plant follows the linearised model's within 2 % over 120 s."""
    k = orifice.calibrate()["k_o"]
    h1, h2 = orifice.OPERATING_CM
    q = k * math.sqrt(h1 - h2)
    u_eq = [(0.1795 * math.sqrt(h1) + q) / 0.1944, (0.1795 * math.sqrt(h2) - q) / 0.1944]
    plant = Plant(PlantParams(h0=(h1, h2), coupling="orifice", coupling_open_s=0.0,
                              orifice_k=k, u_min=-100.0, u_max=100.0, max_step_s=0.01))
    plant.command(u_eq)
    plant.advance_to(10.0)
    assert plant.h == pytest.approx([h1, h2], abs=1e-9)  # an equilibrium
    plant.command([u_eq[0] + 0.05, u_eq[1]])
    A, B = orifice.linearised(k)
    w, V = np.linalg.eigh(A)
    for t in (10.0, 30.0, 60.0, 120.0):
        plant.advance_to(10.0 + t)
        lin = (V @ np.diag((np.exp(w * t) - 1.0) / w) @ V.T @ B)[1, 0] * 0.05
        assert plant.h[1] - h2 == pytest.approx(lin, rel=0.02)


def test_the_fit_minimises_the_path_distance_and_the_bound_holds_tank_2():
    fit = orifice.best_fit()
    cost = lambda k: sum(e * e for e in orifice.path_errors(k).values())  # noqa: E731
    assert cost(fit) < cost(fit * 0.98) and cost(fit) < cost(fit * 1.02)
    top = orifice.reachable_max()
    # at the bound, tank 1 at 15 cm, tank 2 at 5 cm: the orifice alone feeds tank 2's outflow
    assert top * math.sqrt(orifice.TOP_CM - 5.0) == pytest.approx(0.1795 * math.sqrt(5.0))
    assert top < fit  # here the bound decides: the fit itself would drown tank 2
    gains = orifice.dc_gains(orifice.calibrate()["k_o"])
    assert gains[(0, 1)] == pytest.approx(gains[(1, 0)])  # one orifice: one DC gain both ways
