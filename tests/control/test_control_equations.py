"""Each equation against values worked out by hand (numbers in the comments)."""

import math

import pytest

from rigd.control.controllers.ablsmc import ABLSMC, AblsmcGains
from rigd.control.controllers.asmc import ASMC, AsmcGains
from rigd.control.controllers.dobsmc import (DOBSMC35, DOBSMC36, NDOSMC, Dobsmc35Gains,
                                             Dobsmc36Gains, NdosmcGains)
from rigd.control.estimator import euler_pass, least_squares
from rigd.control.model import TankModel
from rigd.control.observer import OutputDO, StateDO
from rigd.control import signals

G = (0.1944,)
# common operating point: x = 4 cm -> F = -0.1795 * 2 = -0.359; dhat_dot = 0.3; yr_dot = 0.1
F, DD, YRD = [-0.359], [0.3], [0.1]
EQ = -(-0.359 + 0.3 - 0.1) / 0.1944  # -(CG)^-1 (C F + C dhat_dot - C yr_dot) = 0.81790...


def test_model_drift_and_rk4_step_74():
    m = TankModel((-0.1795, -0.2), (0.1944, 0.1))
    assert m.F([4.0, 9.0]) == pytest.approx([-0.359, -0.6])
    assert m.F([-1.0, 0.0]) == [0.0, 0.0]  # sqrt of a level clamped at 0
    # equilibrium of (74): u = -k1 sqrt(x) / k2 holds the level
    x = [10.0]
    u = [0.1795 * math.sqrt(10.0) / 0.1944]
    m1 = TankModel((-0.1795,), (0.1944,))
    assert m1.step(x, u, 0.1)[0] == pytest.approx(10.0, abs=1e-12)
    # empty tank, u = 1 V: x(t) ~ k2 t for small t
    assert m1.step([0.0], [1.0], 1e-3)[0] == pytest.approx(0.1944e-3, rel=1e-2)


def test_output_do_rate_and_exact_zoh_step():
    do = OutputDO(alpha=15.0)
    # dhat_dot = alpha (y - x - dhat) = 15 (5 - 4 - 0.5) = 7.5
    assert do.rate([5.0], [4.0], [0.5]) == [7.5]
    # ZOH: dhat + (1 - e^{-alpha dt})(d - dhat) = 0.5 + (1 - e^{-0.15}) 0.5 = 0.5696...
    assert do.step([5.0], [4.0], [0.5], 0.01)[0] == pytest.approx(0.5 + (1 - math.exp(-0.15)) * 0.5)


def test_state_do_13_14():
    do = StateDO(alpha=15.0)
    assert do.estimate([0.1], [2.0]) == [pytest.approx(30.1)]  # p + alpha x (14)
    # p' = -15 * 0.1 - 225 * 2 - 15 * 0.5 = -459.0  (13)
    assert do.p_rate([0.1], [2.0], [0.5]) == [pytest.approx(-459.0)]


def test_asmc_31():
    c = ASMC(G, AsmcGains(C=0.1, w=1.1, delta=10.15, beta0=0.5, beta_max=1e3))
    # e = -2 -> sigma = -0.2; u = EQ - (1.1 * -0.2 + 0.5 * 0.1 * sqrt(0.2) * -1) / (0.1 * 0.1944)
    u = c.update([-2.0], F, DD, YRD, 0.0)
    assert u[0] == pytest.approx(13.285014391718002)
    assert c.sigma == [pytest.approx(-0.2)]
    # (32): beta' = delta ||C|| ||sigma||^{3/2} = 10.15 * 0.1 * 0.2^1.5
    c.adapt(0.01, [0.0], [False])
    assert c.beta[0] == pytest.approx(0.5 + 0.01 * 10.15 * 0.1 * 0.2 ** 1.5)


def test_ablsmc_43_to_48():
    c = ABLSMC(G, AblsmcGains(C=30.5, w=0.15, rho1=0.05, rho2=0.12, beta0=0.5, kappa0=0.5,
                              beta_max=1e3, kappa_max=1e3, dydu="G"))
    # e = -0.1 -> sigma = -3.05, phi = tanh(0.5 * 0.5 * -3.05) = -0.642547...  (47)
    u = c.update([-0.1], F, DD, YRD, 0.0)
    assert c.phi[0] == pytest.approx(-0.642547152682299)
    assert u[0] == pytest.approx(2.547703582001798)  # (43)
    # (48) in its printed exp form: psi = s e^{-ks} / (1 + e^{-ks})^2 = -0.44768903...
    # (44): beta' = rho1 s phi = 0.0979884...; (45): kappa' = rho2 beta s psi = 0.0819270...
    c.adapt(0.1, [0.0], [False])
    assert c.beta[0] == pytest.approx(0.5 + 0.1 * 0.0979884407840506)
    assert c.kappa[0] == pytest.approx(0.5 + 0.1 * 0.08192709283626363)


@pytest.mark.parametrize("dydu,value,scale", [("G", 1.0, 1.0), ("G_Ts", 1.0, 0.1),
                                               ("constant", 0.5, 0.5 / 0.1944)])
def test_ablsmc_dydu_choices_scale_adaptation(dydu, value, scale):
    c = ABLSMC(G, AblsmcGains(dydu=dydu, dydu_value=value))  # Table 2
    c.update([-0.1], F, DD, YRD, 0.0)
    c.adapt(0.1, [0.0], [False])  # S = C (dy/du) (CG)^-1 scales both rates
    assert c.beta[0] == pytest.approx(0.5 + 0.1 * 0.0979884407840506 * scale)


def test_ablsmc_rejects_unknown_dydu():
    with pytest.raises(ValueError, match="dydu"):
        AblsmcGains(dydu="H")


def test_dobsmc35_A1_A5():
    c = DOBSMC35(G, Dobsmc35Gains(C=5.0, omega=10.5))
    # s = 5 (-0.1) + 5 (0.3) = 1 > 0 -> u = EQ - 10.5 / (5 * 0.1944)
    assert c.update([-0.1], F, DD, YRD, 0.0)[0] == pytest.approx(-9.984567901234568)
    assert c.sigma == [pytest.approx(1.0)]


def test_dobsmc36_B1_B6():
    c = DOBSMC36(G, Dobsmc36Gains(C=10.5, omega1=0.5, omega2=5.5, lambda_=0.9))
    c.start([-1.0], F, [0.0], YRD, [0.0])  # s(0) = -10.5
    # t_c = 1: s = 2.1, s' = 2.1 + 10.5 e^{-0.9} = 6.36898...;
    # u = EQ - (0.9 (-10.5) e^{-0.9} + 0.5 s' + 5.5) / (10.5 * 0.1944)
    u = c.update([-0.1], F, DD, YRD, 1.0)
    assert c.sigma[0] == pytest.approx(6.368981427276291)
    assert u[0] == pytest.approx(-1.5544324069613384)


def test_ndosmc_C1_C5():
    c = NDOSMC(G, NdosmcGains(C=2.5, omega=10.25))
    # s = 2.5 (-0.1) < 0 -> u = EQ + 10.25 / (2.5 * 0.1944)
    assert c.update([-0.1], F, DD, YRD, 0.0)[0] == pytest.approx(21.90843621399177)


def test_sign_of_zero_is_zero():
    c = NDOSMC(G, NdosmcGains(C=2.5, omega=10.25))
    assert c.update([0.0], [0.0], [0.0], [0.0], 0.0) == [0.0]


def test_two_tank_asmc_uses_the_vector_norm():
    # shared gains: ||sigma|| over both tanks (31); sigma = 0.1 [-3, 4] -> ||sigma|| = 0.5
    c = ASMC((0.1944, 0.2), AsmcGains(C=0.1, w=1.1, delta=10.15, beta0=0.5, beta_max=1e3))
    u = c.update([-3.0, 4.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 0.0)
    r = 0.5 * 0.1 * math.sqrt(0.5)
    assert u[0] == pytest.approx(-(1.1 * -0.3 - r) / (0.1 * 0.1944))
    assert u[1] == pytest.approx(-(1.1 * 0.4 + r) / (0.1 * 0.2))
    per = ASMC((0.1944, 0.2), AsmcGains(C=0.1, w=1.1, delta=10.15, beta0=0.5, beta_max=1e3,
                                        per_tank=True))
    u2 = per.update([-3.0, 4.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 0.0)
    assert u2[0] == pytest.approx(-(1.1 * -0.3 - 0.5 * 0.1 * math.sqrt(0.3)) / (0.1 * 0.1944))


def test_paper_reference_profiles_78_80_81():
    r78 = signals.paper_preset("eq78")
    assert r78(87.0) == (10.0, 0.0)
    v, d = r78(100.0)
    assert v == pytest.approx(10 + 3 * math.sin(15.0)) and d == pytest.approx(0.45 * math.cos(15.0))
    d79 = signals.paper_preset("eq79")
    assert d79(49.9)[0] == 0.0
    assert d79(60.0)[0] == pytest.approx(1.5 * math.sin(0.84))
    assert d79(120.0)[0] == pytest.approx(1.5 + 1.5 * math.sin(1.68))
    r80 = signals.paper_preset("eq80")
    assert r80(100.0)[0] == 10.0
    assert r80(300.0)[0] == pytest.approx(10 + 5 * math.sin(10.5))
    # square(0.03 t): +1 for the first half period (t mod 209.44 < 104.72)
    assert r80(600.0)[0] == (13.0 if (0.03 * 600.0) % (2 * math.pi) < math.pi else 7.0)
    assert signals.paper_preset("eq81")(500.0) == (5.0, 0.0)


def test_piecewise_rejects_unordered_segments():
    with pytest.raises(ValueError, match="increase"):
        signals.Piecewise((0.0, 5.0, 5.0), (signals.Constant(1),) * 3)


def test_parameter_estimator_68_70_converges_on_exact_data():
    # simulate (66) with known k under persistently exciting input (random steps every 5 s)
    import random

    k1, k2, dt = -0.1795, 0.1944, 0.01
    m = TankModel((k1,), (k2,))
    rng = random.Random(1)
    x, xs, us, u = [2.0], [], [], 3.0
    for i in range(60000):
        if i % 500 == 0:
            u = rng.uniform(0.0, 6.0)
        xs.append(x[0])
        us.append(u)
        x = m.step(x, [u], dt)
    import numpy as np

    k, _ = euler_pass([0.0, 0.0], xs, us, dt, a=-2.0, p=0.5)
    assert k[0] == pytest.approx(k1, rel=0.01) and k[1] == pytest.approx(k2, rel=0.01)
    kl, r2 = least_squares(np.array(xs), np.array(us), dt)
    assert kl[0] == pytest.approx(k1, rel=1e-3) and kl[1] == pytest.approx(k2, rel=1e-3)
    assert r2 > 0.999
