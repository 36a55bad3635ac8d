"""`rigd replay LOG --as KIND`: what another law would have done on a logged run.

1. The plant: k1..k4 of the model (74) identified from the log (the Section 6.1 estimator,
   rigd.logs.identify) over a window where the tanks are uncoupled: before the coupling valve
   opens when the log's config says when (the simulated rig), else the whole log or
   `--fit-window`; or the log's own nominal model (`--plant model`).
2. The disturbance: everything the model does not explain, as an output disturbance (73):
   d(t) = y(t) - x(t), x the model driven by the logged pump voltages (`residual`); or the
   DO's logged estimate dhat (`--disturbance dhat`, which is relative to the log's nominal
   model, so it takes that model). Coupling flow, model error, sensor noise and offset all
   land in d, as they happened on the logged run.
3. Both laws against that plant and that disturbance, through the daemon's own loop on the
   virtual clock: the logged law first (a check: it must reproduce the log, since under the
   logged u the reconstruction gives the logged y exactly), then KIND.

What it cannot know: d is taken as exogenous, so a part of it that would have changed under
the other law (the coupling flow follows the levels) is held as it was. With both laws
tracking the same references the levels, and so that part, differ little.
"""

from __future__ import annotations

import bisect
import copy
import dataclasses
from typing import Any

from ..config import Config, from_log
from ..console import say
from ..errors import EXIT_OK, EXIT_USAGE
from .read import LogError
from ..config.loader import OFFLINE_SETS, apply_sets


H_MAX = 1000.0  # cm: the model's level may pass the tank's top; the spill, if any, is in d


class Series:
    """A logged signal as an output disturbance d(t) -> (value, slope): linear between the
    logged ticks, held before the first and after the last."""

    def __init__(self, t: list[float], v: list[float]) -> None:
        self.t, self.v = t, v

    def __call__(self, t: float) -> tuple[float, float]:
        ts, vs = self.t, self.v
        i = bisect.bisect_right(ts, t) - 1
        if i < 0:
            return vs[0], 0.0
        if i >= len(ts) - 1:
            return vs[-1], 0.0
        slope = (vs[i + 1] - vs[i]) / (ts[i + 1] - ts[i])
        return vs[i] + slope * (t - ts[i]), slope


def fit_window(cfg: Config, t_end: float) -> tuple[float, float]:
    """Where the tanks are uncoupled, as far as the log's config tells: before the simulated
    coupling valve opens; otherwise the whole log."""
    d = cfg.driver
    if getattr(d, "kind", None) == "sim" and cfg.rig.tanks == 2 and d.coupling.mode != "off":
        return 0.0, min(d.coupling.open_at_s, t_end)
    return 0.0, t_end


def identify_plant(log, cfg: Config, window: tuple[float, float]) -> dict[str, Any]:
    """k_odd, k_even per tank by the Section 6.1 estimator over window."""
    import numpy as np

    from .identify import estimate

    s = log.samples
    m = (s["t"] >= window[0]) & (s["t"] < window[1])
    if int(m.sum()) < 10:
        raise ValueError(f"{log.path}: {int(m.sum())} samples in the fit window "
                         f"{window[0]:g}-{window[1]:g} s: too few to identify the plant")
    dt = float(np.median(np.diff(s["t"])))
    tanks = [estimate(s[f"y{i}"][m].astype(np.float64), s[f"u{i}"][m].astype(np.float64), dt)
             for i in range(1, cfg.rig.tanks + 1)]
    k_odd, k_even = [t["k"][0] for t in tanks], [t["k"][1] for t in tanks]
    bad = [i + 1 for i in range(len(tanks)) if not (k_odd[i] < 0.0 < k_even[i])]
    if bad:
        raise ValueError(f"{log.path}: identification over {window[0]:g}-{window[1]:g} s gives "
                         f"no physical plant for tank(s) {bad} (k_odd {k_odd}, k_even "
                         f"{k_even}: a noisy or chattering log excites the estimator poorly); "
                         f"use --plant model (the log's [model]) or another --fit-window")
    return {"k_odd": k_odd, "k_even": k_even, "window_s": list(window),
            "passes": [t["passes"] for t in tanks]}


def residual(log, cfg: Config, k_odd: list[float], k_even: list[float]) -> list[Series]:
    """d = y - x, x the plant model (the sim's own RK4, uncoupled) under the logged u, sampled
    where the loop read y (advance to t_k, read, then the tick's u is applied)."""
    from ..drivers.sim.plant import Plant, PlantParams

    s, n = log.samples, cfg.rig.tanks
    t = s["t"].tolist()
    y = [s[f"y{i}"].tolist() for i in range(1, n + 1)]
    u = [s[f"u{i}"].tolist() for i in range(1, n + 1)]
    h0 = tuple(max(0.0, yi[0]) for yi in y)
    plant = Plant(PlantParams(k_odd=tuple(k_odd), k_even=tuple(k_even), h0=h0, coupling="off",
                              u_min=-1e9, u_max=1e9, h_max=H_MAX,
                              max_step_s=cfg.driver.max_step_s if hasattr(
                                  cfg.driver, "max_step_s") else 0.01))
    d = [[0.0] * len(t) for _ in range(n)]
    for k, tk in enumerate(t):
        plant.advance_to(tk)
        for i in range(n):
            d[i][k] = y[i][k] - plant.h[i]
        plant.command([u[i][k] for i in range(n)])
    return [Series(t, di) for di in d]


def plant_config(log, kind: str, k_odd: list[float], k_even: list[float],
                 sets: list[str]) -> Config:
    """The log's config with `kind` as the law (its table from the log, else Table 2), on a
    simulated rig of the identified tanks, uncoupled, ideal sensors and pumps, no spill (the
    log's imperfections are in d), virtual clock, no log."""
    raw = copy.deepcopy(log.meta["config"])
    cfg = from_log(raw)
    n = cfg.rig.tanks
    s = log.samples
    raw["controller"]["kind"] = kind
    raw["driver"] = {"kind": "sim", "tanks": [
        {"k_odd": k_odd[i], "k_even": k_even[i], "h0": max(0.0, float(s[f"y{i + 1}"][0]))}
        for i in range(n)], "coupling": {"mode": "off"}, "h_max": H_MAX,
        "pump": {"u_min": cfg.pumps.u_min, "u_max": cfg.pumps.u_max}}
    raw["loop"] = {**raw.get("loop", {}), "clock": "virtual", "speed": 0.0}
    raw["log"] = {"enabled": False}
    raw["rerun"] = {"mode": "off"}
    raw["rig"]["duration_s"] = float(s["t"][-1]) if len(s) else cfg.rig.duration_s
    apply_sets(raw, [*sets, *OFFLINE_SETS])
    return from_log(raw, f"{log.path} --as {kind}")  # ConfigError: a --set gave a bad value


def replay_as(log, kind: str, plant: str = "identified", source: str = "residual",
              window: tuple[float, float] | None = None, sets: list[str] = ()) -> dict[str, Any]:
    """The logged summary, the logged law on the reconstruction (the check) and `kind` on it."""
    from ..drivers.sim.driver import SimDriver
    from .recompute import config_of, summary_of
    from ..run import execute
    from ..summary import summarise

    cfg = config_of(log)
    s = log.samples
    if len(s) < 10:
        raise ValueError(f"{log.path}: {len(s)} samples: too few to reconstruct the run")
    if source == "dhat":
        plant = "model"  # dhat estimates y - xhat of the log's nominal model
    t_end = float(s["t"][-1])
    if plant == "model":
        m = cfg.model
        found = {"k_odd": [m.k1, m.k3][:cfg.rig.tanks], "k_even": [m.k2, m.k4][:cfg.rig.tanks],
                 "window_s": None}
    else:
        found = identify_plant(log, cfg, window or fit_window(cfg, t_end))
    ko, ke = found["k_odd"], found["k_even"]
    if source == "dhat":
        t = s["t"].tolist()
        dist = [Series(t, s[f"dhat{i}"].tolist()) for i in range(1, cfg.rig.tanks + 1)]
    else:
        dist = residual(log, cfg, ko, ke)
    runs = {}
    for label, k in (("check", cfg.controller.kind), ("counterfactual", kind)):
        c = plant_config(log, k, ko, ke, list(sets) if label == "counterfactual" else [])
        drv = SimDriver(c.driver, c.rig.tanks)
        drv.plant.params = dataclasses.replace(drv.plant.params, disturbance=tuple(dist))
        _, res = execute(c, progress=False, handle_signals=False, driver=drv)
        runs[label] = summarise(c, res)
    d_rms = [float((sum(v * v for v in d.v) / len(d.v)) ** 0.5) for d in dist]
    return {"log": log.path, "logged": summary_of(log), **runs,
            "plant": {"source": plant, **found, "disturbance": source, "d_rms_cm": d_rms}}


def render(r: dict[str, Any]) -> str:
    p = r["plant"]
    n = len(r["logged"]["tanks"])
    head = "| run | controller | " + " | ".join(
        f"‖u{i}‖2 | max abs(u{i}) | ss_eRMS{i} | TV(u{i})" for i in range(1, n + 1)) + " |"
    lines = [f"rigd replay {r['log']} --as {r['counterfactual']['controller']}", "", head,
             "|" + "---|" * (2 + 4 * n)]
    for label, key in (("logged run", "logged"),
                       ("logged law, reconstructed plant (check)", "check"),
                       ("counterfactual, reconstructed plant", "counterfactual")):
        s = r[key]
        cells = [f"{t['u_norm2']:.4f} | {t['u_max']:.4f} | {t['ss_erms']:.4f} | {t['u_tv']:.1f}"
                 for t in s["tanks"]]
        lines.append(f"| {label} | {s['controller']} | " + " | ".join(cells) + " |")
    ks = ", ".join(f"tank {i + 1}: k_odd {a:.5f}, k_even {b:.5f}"
                   for i, (a, b) in enumerate(zip(p["k_odd"], p["k_even"])))
    where = (f"identified (Section 6.1 estimator (68)-(70)) over {p['window_s'][0]:g}-"
             f"{p['window_s'][1]:g} s" if p["source"] == "identified" else
             "the log's nominal model [model]")
    dist = ("d = y - x, x the plant under the logged u" if p["disturbance"] == "residual"
            else "d = the logged DO estimate dhat")
    lines += ["", f"plant: {where}: {ks}",
              f"disturbance: {dist} (RMS " + ", ".join(f"{v:.3f}" for v in p["d_rms_cm"])
              + " cm); the check row reproduces the logged run when the reconstruction holds",
              f"stop: logged {r['logged']['stop_reason']}; counterfactual "
              f"{r['counterfactual']['stop_reason']}"]
    return "\n".join(lines)


def main(args) -> int:
    """`rigd replay LOG --as KIND`: the logged run and KIND's beside it (rigd.cli.logs sends
    replay's --as here)."""
    from ..config import ConfigError
    from ..control import controllers
    from .replay import read_or_say
    from ..summary import to_json

    logs = read_or_say(args.logs)
    if logs is None:
        return EXIT_USAGE
    if len(logs) != 1 or args.csv or args.plot or args.rerun:
        say("rigd replay: --as takes exactly one log, without --csv, --plot or --rerun")
        return EXIT_USAGE
    if args.as_kind not in controllers.tracking():
        say(f"rigd replay: --as {args.as_kind}: not a closed-loop law; known: "
            f"{', '.join(controllers.tracking())}")
        return EXIT_USAGE
    window = tuple(args.fit_window) if args.fit_window else None
    if window is not None and not window[0] < window[1]:
        say("rigd replay: --fit-window T0 T1 needs T0 < T1")
        return EXIT_USAGE
    try:
        r = replay_as(logs[0], args.as_kind, args.plant, args.disturbance, window, args.sets)
    except (ConfigError, LogError, ValueError) as exc:
        say(f"rigd replay: {exc}")
        return EXIT_USAGE
    say(to_json(r) if args.json else render(r), out=True)
    return EXIT_OK
