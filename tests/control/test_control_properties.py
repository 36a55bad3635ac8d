"""Property tests of the ABLSMC functions (47)-(48) and of the adaptive laws (32), (44)-(45)."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from rigd.control.controllers.ablsmc import ABLSMC, AblsmcGains, phi, psi
from rigd.control.controllers.asmc import ASMC, AsmcGains

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
kappas = st.floats(min_value=1e-3, max_value=1e3)
G = (0.1944, 0.1944)


def _ablsmc(**kw):
    return ABLSMC(G, AblsmcGains(beta_max=1e6, kappa_max=1e6, **kw))  # Table 2


@given(kappa=kappas, s=finite)
def test_phi_is_bounded_odd_and_signed_like_sigma(kappa, s):
    c = _ablsmc()
    c.kappa = [kappa]
    c.update([s / 30.5, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 0.0)
    phi = c.phi[0]
    assert -1.0 <= phi <= 1.0  # (47) lies in [-1, 1], with no overflow for large kappa sigma
    assert math.isfinite(phi)
    assert phi * s >= 0.0
    # (47) equals its printed exp form where that form does not overflow
    a = kappa * c.sigma[0]
    if abs(a) < 50:
        assert math.isclose(phi, (1 - math.exp(-a)) / (1 + math.exp(-a)), abs_tol=1e-12)


@given(kappa=kappas, s=finite)
def test_psi_sign_and_bound(kappa, s):
    # psi_i = sigma_i / (4 cosh^2(kappa sigma_i / 2)) (48): sigma psi >= 0, |psi| <= |sigma| / 4
    v = psi(kappa, s)
    assert math.isfinite(v) and s * v >= 0.0
    assert abs(v) <= abs(s) / 4 + 1e-12
    a = kappa * s
    if abs(a) < 50:  # equals the printed exp form where that form is representable
        assert math.isclose(v, s * math.exp(-a) / (1 + math.exp(-a)) ** 2, rel_tol=1e-9,
                            abs_tol=1e-300)


@given(kappa=kappas, s=st.floats(min_value=-1e3, max_value=1e3))
def test_dphi_dkappa_is_twice_psi_59(kappa, s):
    h = 1e-6 * max(1.0, kappa)
    num = (phi(kappa + h, s) - phi(kappa - h, s)) / (2 * h)
    assert math.isclose(num, 2 * psi(kappa, s), rel_tol=1e-4, abs_tol=1e-6)


errors = st.lists(st.tuples(finite, finite), min_size=1, max_size=40)


@settings(max_examples=200)
@given(seq=errors, dydu=st.sampled_from(["G", "G_Ts", "constant"]))
def test_ablsmc_gains_never_decrease(seq, dydu):
    c = _ablsmc(dydu=dydu)
    beta, kappa = c.beta[0], c.kappa[0]
    for e1, e2 in seq:
        c.update([e1 * 1e-3, e2 * 1e-3], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 0.0)
        c.adapt(0.01, [0.0, 0.0], [False, False])
        assert c.beta[0] >= beta and c.kappa[0] >= kappa  # (44)-(45): rates >= 0 while beta >= 0
        beta, kappa = c.beta[0], c.kappa[0]


@settings(max_examples=200)
@given(seq=errors)
def test_asmc_gain_never_decreases_and_respects_its_bound(seq):
    c = ASMC(G, AsmcGains(beta_max=50.0))
    beta = c.beta[0]
    for e1, e2 in seq:
        c.update([e1, e2], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 0.0)
        c.adapt(0.01, [0.0, 0.0], [False, False])
        assert beta <= c.beta[0] <= 50.0  # (32) grows; the configured bound caps it
        beta = c.beta[0]
