"""ABLSMC, Theorem 4, (43)-(48): the paper's proposed adaptive boundary-layer law."""

from __future__ import annotations

from math import tanh

from .base import equivalent, groups_for

DYDU_CHOICES = ("G", "G_Ts", "constant")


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

    def update(self, e, F, dhat_dot, yr_dot, t_c):
        c, g = self.c, self.g
        sigma = self.sigma = [c * ei for ei in e]  # (27)
        u = equivalent(g, F, dhat_dot, yr_dot)
        phi = self.phi
        for i, s in enumerate(sigma):
            j = self._gid[i]
            phi[i] = p = tanh(0.5 * self.kappa[j] * s)  # (47), tanh form avoids exp overflow
            u[i] -= (self.w * s + self.beta[j] * abs(c) * p) / (c * g[i])  # (43)
        return u

    def _s(self, i: int, dt: float) -> float:
        """Diagonal entry of S = C (dy/du) (CG)^-1 for the configured dy/du."""
        if self.dydu == "G":
            return 1.0
        if self.dydu == "G_Ts":
            return dt
        return self.dydu_value / self.g[i]

    def adapt(self, dt: float, saturated: list[bool]) -> bool:
        held = False
        sigma, phi = self.sigma, self.phi
        for j, grp in enumerate(self.groups):
            if any(saturated[i] for i in grp):  # anti-windup: frozen while a pump saturates
                held = True
                continue
            beta = self.beta[j]
            db = dk = 0.0
            for i in grp:
                s, p, S = sigma[i], phi[i], self._s(i, dt)
                psi = 0.25 * s * (1.0 - p * p)  # (48): 1/cosh^2(a) = 1 - tanh^2(a)
                db += s * S * p
                dk += s * S * psi
            b = beta + dt * self.rho1 * db  # (44)
            k = self.kappa[j] + dt * self.rho2 * beta * dk  # (45)
            if b > self.beta_max:
                b, held = self.beta_max, True
            if k > self.kappa_max:
                k, held = self.kappa_max, True
            self.beta[j], self.kappa[j] = b, k
        return held

    def gains(self) -> tuple[float, float]:
        return self.beta[0], self.kappa[0]
