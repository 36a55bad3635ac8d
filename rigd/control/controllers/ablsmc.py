"""ABLSMC, Theorem 4, (43)-(48): the paper's proposed adaptive boundary-layer law."""

from __future__ import annotations

from math import exp, tanh

from .base import groups_for

DYDU_CHOICES = ("G", "G_Ts", "constant")


def phi(kappa: float, sigma: float) -> float:
    """(47): (1 - e^{-k s}) / (1 + e^{-k s}) = tanh(k s / 2); the tanh form never overflows."""
    return tanh(0.5 * kappa * sigma)


def psi(kappa: float, sigma: float) -> float:
    """(48): s e^{-k s} / (1 + e^{-k s})^2 = s / (4 cosh^2(k s / 2)), evaluated with e^{-|k s|}
    (the expression is even in k s), so it neither overflows nor cancels."""
    q = exp(-abs(kappa * sigma))
    return sigma * q / ((1.0 + q) * (1.0 + q))


class ABLSMC:
    """u = -(CG)^-1 [C F + C dhat_dot - C yr_dot + w sigma + beta ||C|| phi(kappa, sigma)] (43),
    phi_j = tanh(kappa sigma_j / 2) (47), psi_i = sigma_i / (4 cosh^2(kappa sigma_i / 2)) (48),
    beta' = rho1 sigma^T S phi (44), kappa' = rho2 beta sigma^T S psi (45), S = C (dy/du) (CG)^-1.

    dy/du is not defined in the paper (equations.md **Decision**: a named choice):
    "G" gives S = I, "G_Ts" gives S = Ts I, "constant" gives S_i = dydu_value / g_i.
    """

    kind = "ablsmc"

    def __init__(self, g: tuple[float, ...], C: float, w: float, rho1: float, rho2: float,
                 beta0: float, kappa0: float, beta_max: float, kappa_max: float,
                 dydu: str = "G", dydu_value: float = 1.0, per_tank: bool = False) -> None:
        if dydu not in DYDU_CHOICES:
            raise ValueError(f"dydu must be one of {DYDU_CHOICES}, got {dydu!r}")
        self.g, self.c, self.w, self.rho1, self.rho2 = g, C, w, rho1, rho2
        self.beta_max, self.kappa_max = beta_max, kappa_max
        self.dydu, self.dydu_value = dydu, dydu_value
        self.groups = groups_for(len(g), per_tank)
        self.beta = [beta0] * len(self.groups)
        self.kappa = [kappa0] * len(self.groups)
        self.sigma = [0.0] * len(g)
        self.phi = [0.0] * len(g)
        self._gid = [0] * len(g)
        for j, grp in enumerate(self.groups):
            for i in grp:
                self._gid[i] = j

    def start(self, e: list[float], dhat_dot: list[float]) -> None:
        return None

    def update(self, e: list[float], F: list[float], dhat_dot: list[float],
               yr_dot: list[float], t_c: float) -> list[float]:
        c, g, w, beta, kappa, gid = self.c, self.g, self.w, self.beta, self.kappa, self._gid
        cabs = abs(c)
        sigma = self.sigma = [c * ei for ei in e]  # (27)
        phi = self.phi
        u = []
        for i, s in enumerate(sigma):
            j = gid[i]
            phi[i] = p = tanh(0.5 * kappa[j] * s)  # (47), tanh form avoids exp overflow
            ui = -(F[i] + dhat_dot[i] - yr_dot[i]) / g[i]  # equivalent part, base.equivalent
            u.append(ui - (w * s + beta[j] * cabs * p) / (c * g[i]))  # (43)
        return u

    def adapt(self, dt: float, saturated: list[bool]) -> bool:
        held = False
        sigma, phi, g, rho1, rho2 = self.sigma, self.phi, self.g, self.rho1, self.rho2
        s_all = 1.0 if self.dydu == "G" else dt if self.dydu == "G_Ts" else None
        for j, grp in enumerate(self.groups):
            frozen = False
            for i in grp:
                if saturated[i]:  # anti-windup: frozen while a pump saturates
                    frozen = True
                    break
            if frozen:
                held = True
                continue
            beta = self.beta[j]
            db = dk = 0.0
            for i in grp:
                s, p = sigma[i], phi[i]
                S = s_all if s_all is not None else self.dydu_value / g[i]  # S = C dy/du (CG)^-1
                psi = 0.25 * s * (1.0 - p * p)  # (48): 1/cosh^2(a) = 1 - tanh^2(a)
                db += s * S * p
                dk += s * S * psi
            b = beta + dt * rho1 * db  # (44)
            k = self.kappa[j] + dt * rho2 * beta * dk  # (45)
            if b > self.beta_max:
                b, held = self.beta_max, True
            if k > self.kappa_max:
                k, held = self.kappa_max, True
            self.beta[j], self.kappa[j] = b, k
        return held

    def gains(self) -> tuple[float, float]:
        return self.beta[0], self.kappa[0]

    def peak_gains(self) -> tuple[float, float]:
        return max(self.beta), max(self.kappa)
