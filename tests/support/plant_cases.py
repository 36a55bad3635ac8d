"""The sim plant's reference regimes (one tank or two, the orifice or the paths, pump lag, the
deadband, dry and spilling) and a trajectory through each: tests/drivers/test_sim_plant.py holds
them to 34a70f5's bits, compiled and pure (a fresh interpreter imports this module)."""

from __future__ import annotations

import hashlib
import json

from rigd.drivers.sim.plant import Plant, PlantParams

CASES = {
    "one tank": dict(k_odd=(-0.1795,), k_even=(0.1944,), h0=(3.0,), coupling="off"),
    "two tanks, the orifice opening at 0.5 s": dict(h0=(12.0, 2.0), coupling="orifice",
                                                    coupling_open_s=0.5),
    "the orifice with pump lag": dict(h0=(8.0, 9.5), coupling="orifice", lag_s=0.2),
    "the paths opening at 0.3 s": dict(h0=(4.0, 6.0), coupling="paths", coupling_open_s=0.3),
    "the paths with pump lag": dict(h0=(4.0, 6.0), coupling="paths", lag_s=0.3),
    "one tank with pump lag": dict(k_odd=(-0.2,), k_even=(0.21,), h0=(1.0,), coupling="off",
                                   lag_s=0.05),
    "dry and spilling, deadband": dict(h0=(29.95, 0.001), coupling="orifice", deadband=0.7,
                                       h_max=30.0, orifice_k=2.0),
}
CMDS = [(3.0, 2.0), (15.0, -2.0), (0.5, 11.0), (-1.0, 0.69), (12.0, 12.0), (0.0, 4.2)]


def trajectory(kw):
    pr = PlantParams(max_step_s=0.01, u_min=-5.0, u_max=20.0, **kw)
    plant, n, out = Plant(pr), pr.n, []
    for k in range(60):
        plant.command(list(CMDS[k % len(CMDS)][:n]))
        plant.advance_to((k + 1) * 0.037)
        out.append([v.hex() for v in (*plant.h, *plant.c, *plant.p)])
    return {"end": out[-1], "sha256": hashlib.sha256(json.dumps(out).encode()).hexdigest()}
