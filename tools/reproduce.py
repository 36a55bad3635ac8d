"""Reproduce the paper's Tables 1, 3 and 4 (and its figures) with rigd, in one command:

    .venv/bin/python tools/reproduce.py [--out docs/reproduction]

Table 1: the output DO (3)-(4) (as decided in docs/paper.md) and the state DO (13)-(14) on
Examples 1 and 2, for disturbances chosen here (the paper only draws them). Tables 3 and 4: the
paper's five controllers and the lab's PI baseline (a sixth row, no paper figure) through
rigd's own loop on the virtual clock (config/paper-table3.toml; Table 4 on the default job's
calibrated orifice, config/sim.toml, and on the paper's literal coupling paths,
config/sim-paths.toml), for each dy/du choice of ABLSMC. Every figure is printed beside the
paper's (shared/paper/tables.json) with the ratio; PNGs and REPORT.md go to --out.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rigd.drivers.sim.plant import Plant, PlantParams  # noqa: E402
from rigd.config import load  # noqa: E402
from rigd.control import signals  # noqa: E402
from rigd.control.metrics import erms  # noqa: E402
from rigd.control.model import TankModel  # noqa: E402
from rigd.control.observer import OutputDO, StateDO  # noqa: E402
from rigd.control import controllers  # noqa: E402
from rigd.runtime.record import fields  # noqa: E402
from rigd.run import execute  # noqa: E402
from rigd.summary import summarise  # noqa: E402

PAPER_KINDS = ("asmc", "dobsmc35", "dobsmc36", "ndosmc", "ablsmc")  # the paper's row order
KINDS = [*PAPER_KINDS, *(k for k in controllers.tracking() if k not in PAPER_KINDS)]  # + PI
LABEL = {"asmc": "ASMC", "dobsmc35": "DOB-SMC [35]", "dobsmc36": "DOB-SMC [36]",
         "ndosmc": "NDO-SMC [27]", "ablsmc": "ABLSMC", "pi": "PI (SIMC)"}
DYDU = [("G", 1.0), ("G_Ts", 1.0), ("constant", 1.0)]


def _paper() -> dict:
    for base in (ROOT.parent / "shared", ROOT / "shared"):
        p = base / "paper" / "tables.json"
        if p.exists():
            return json.loads(p.read_text())
    raise SystemExit("reproduce: shared/paper/tables.json not found beside the checkout")


class Recorder:
    """A sink keeping the series the figures need (t, y, yr, u, dhat per tank), decimated."""

    def __init__(self, n: int, every: int) -> None:
        names = fields(n)
        self.idx = {k: names.index(k) for k in names}
        self.n, self.every, self.k = n, every, 0
        self.cols: dict[str, list[float]] = {k: [] for k in self._keys()}
        self.umax, self.tmax = -1.0, 0.0  # max|u1| at full rate, and when (the latest, on a tie)

    def _keys(self):
        yield "t"
        for i in range(1, self.n + 1):
            for f in ("y", "yr", "u", "dhat"):
                yield f"{f}{i}"

    def submit(self, rec: tuple) -> None:
        i = self.idx
        a = abs(rec[i["u1"]])
        if a >= self.umax:
            self.umax, self.tmax = a, rec[i["t"]]
        if self.k % self.every == 0:
            for key, col in self.cols.items():
                col.append(rec[i[key]])
        self.k += 1

    def event(self, *a) -> None:
        pass


def _run(path, sets, every):
    cfg = load(path, [*sets, "log.enabled=false"])  # the Recorder keeps what the report needs
    rec = Recorder(cfg.rig.tanks, every)
    t0 = time.perf_counter()
    _, res = execute(cfg, sinks=[rec], progress=False, handle_signals=False)
    s = summarise(cfg, res)
    s["wall_s"] = time.perf_counter() - t0
    return s, rec


# ---- Table 1 -----------------------------------------------------------------------------------

T1_DIST = {  # chosen here: the paper only draws them (Figures 1 and 3)
    "sinusoidal": signals.Sine(0.0, 2.0, 0.2),
    "square": signals.Square(0.0, 2.0, 2 * math.pi / 25.0),
}


def table1(dt: float = 1e-3):
    """Examples 1-2: x' = -0.1795 sqrt(x) + 0.1944 u (+ d_x), u = 3.5, alpha = 15, p(0) = 0.1,
    x(0) = y(0) = 0, 100 s; ERMS (23) over M = 1000 samples at 0.1 s."""
    k1, k2, u0 = -0.1795, 0.1944, 3.5
    model = TankModel((k1,), (k2,))

    def plant(d=None) -> Plant:
        return Plant(PlantParams(k_odd=(k1,), k_even=(k2,), h0=(0.0,), coupling="off",
                                 u_min=-1e3, u_max=1e3, h_max=1e9, disturbance=(d,),
                                 max_step_s=dt))

    steps, every = int(round(100.0 / dt)), int(round(0.1 / dt))
    out = {}
    for name, d in T1_DIST.items():
        # Example 1, (21)-(22): output disturbance, y = x + d; the output DO (decision on (3)-(4))
        rig, do, dhat, series = plant(d), OutputDO(15.0), [0.1], []  # dhat(0) ~ p(0) = 0.1
        rig.command([u0])
        y_prev, x_prev = rig.true_output(0.0), list(rig.h)
        for k in range(1, steps + 1):
            t = k * dt
            dhat = do.step(y_prev, x_prev, dhat, dt)
            rig.advance_to(t)
            y_prev, x_prev = rig.true_output(t), list(rig.h)
            if k % every == 0:
                series.append((t, d(t)[0], dhat[0]))
        out[("d", name)] = series
        # Example 2, (24): state disturbance d_x; the state DO (13)-(14) measures x.
        # d_x enters the plant as an equivalent input u + d_x / k2 (k2 (u + d_x/k2) = k2 u + d_x).
        rig, sdo, p, series = plant(), StateDO(15.0), [0.1], []
        for k in range(1, steps + 1):
            x = list(rig.h)
            p = sdo.step(p, x, [model.F(x)[0] + k2 * u0], dt)  # (13)
            rig.command([u0 + d((k - 1) * dt)[0] / k2])
            rig.advance_to(k * dt)
            if k % every == 0:
                series.append((k * dt, d(k * dt)[0], sdo.estimate(p, list(rig.h))[0]))  # (14)
        out[("dx", name)] = series
    return {key: (erms([r[1] for r in ser], [r[2] for r in ser]), ser)
            for key, ser in out.items()}


# ---- plots -------------------------------------------------------------------------------------

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_table1(t1, out: Path) -> list[str]:
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for ax, key in zip(axes.flat, [("d", "sinusoidal"), ("d", "square"), ("dx", "sinusoidal"),
                                   ("dx", "square")]):
        e, series = t1[key]
        t, d, dh = zip(*series)
        ax.plot(t, d, "k", lw=1.2, label=key[0])
        ax.plot(t, dh, "r--", lw=1.0, label=f"{key[0]} estimate (DO)")
        ax.set_title(f"{'Example 1: output d' if key[0] == 'd' else 'Example 2: state d_x'}, "
                     f"{key[1]} (ERMS {e:.4f})", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("Time (s)")
    fig.tight_layout()
    fig.savefig(out / "fig01-03_observer.png", dpi=110)
    plt.close(fig)
    return ["fig01-03_observer.png"]


def plot_runs(runs: dict, out: Path, name: str, tanks: int, title: str) -> list[str]:
    """Tracking (Figures 8-11 / 16-21 layout) and control input (12-15 / 22-27) per controller."""
    plt = _plt()
    files = []
    for what, ylab in (("tracking", "Level (cm)"), ("control", "Pump voltage (V)")):
        fig, axes = plt.subplots(len(runs), tanks, figsize=(6 * tanks, 2.1 * len(runs)),
                                 sharex=True, squeeze=False)
        for r, (kind, (s, rec)) in enumerate(runs.items()):
            c = rec.cols
            for i in range(tanks):
                ax = axes[r][i]
                if what == "tracking":
                    ax.plot(c["t"], c[f"yr{i + 1}"], "k", lw=1.0, label="yr")
                    ax.plot(c["t"], c[f"y{i + 1}"], "r", lw=0.8, label=f"y ({_label(kind)})")
                else:
                    ax.plot(c["t"], c[f"u{i + 1}"], "b", lw=0.5, label=f"u ({_label(kind)})")
                ax.set_ylabel(ylab, fontsize=8)
                ax.set_title(f"{_label(kind)}, tank {i + 1}", fontsize=8)
                ax.grid(alpha=0.3)
                ax.legend(fontsize=6, loc="lower right")
        for ax in axes[-1]:
            ax.set_xlabel("Time (s)")
        fig.suptitle(f"{title}: {what}", fontsize=10)
        fig.tight_layout()
        f = f"{name}_{what}.png"
        fig.savefig(out / f, dpi=100)
        plt.close(fig)
        files.append(f)
    return files


CHOICES = """## Modelling choices and their effect

- **Output DO** (3)-(4): implemented as the first-order filter the proof (5)-(11) describes,
  `dhat' = alpha (y - x - dhat)`, discretised exactly (ZOH), as decided in docs/paper.md. alpha = 15
  (Example 1's value) for the closed loops, where the paper gives none.
- **x in the laws**: the nominal model's state `xhat` integrated from the applied voltage with (74)
  (docs/paper.md). In the simulation scenario plant and model coincide, so `xhat = x` to 1e-9 cm
  (tests/control/test_closed_loop.py), and `dhat` estimates d1 of (79) alone.
- **dy/du** (44)-(45), undefined in the paper: three named choices; the table above gives each one's
  Table 3 figures and their fit. `G` (S = I) adapts fastest and gives the lowest ss_eRMS at the cost
  of ‖u1‖2; `G_Ts` (S = Ts I) lands closest to the paper's ‖u1‖2; `constant` (S = 1/g) adapts
  5x faster than `G`.
- **PI** (the sixth row, the lab's own baseline; the paper has none): one PI per tank on the
  tracking error, tuned by SIMC on the nominal model (tau_c = 1 s; docs/controllers.md), with
  anti-windup by back-calculation and a bumpless start; no model or disturbance feed-forward,
  so it meets (79)'s steps and (80)'s square wave by feedback alone.
- **Rate and integration**: 1 kHz for Table 3 (fine step), RK4 for both plant (sub-steps <= 1 ms)
  and model. The 100 Hz table shows the rate's effect: the switching laws' ‖u‖2 moves by a few per
  cent, the continuous ABLSMC's hardly at all.
- **Sampling of the norms**: ‖u‖2 from samples every 0.1 s over the run (1501 samples for
  0-150 s), which is what the paper's figures fit; `sqrt(int u^2 dt)` is the rate-independent
  companion (multiply by sqrt(10) to compare it with the 0.1 s norm). Total variation is given at
  0.1 s and at the loop rate: the sign-switching laws chatter at the loop rate (millions of volts of
  TV at 1 kHz), ABLSMC does not.
- **Remaining gaps**: (1) max abs(u1) is 1.6-4x the paper's for every law, and always occurs at
  t = 100.12 s: read literally, (79) steps d1 by 1.5 cm there (and by 0.97 cm at 50 s); the DO turns a
  step of size D into `dhat_dot = alpha D`, and every law feeds `-dhat_dot / g` forward, a spike of
  about 15 * 1.5 / 0.1944 = 116 V for a few tens of ms. The paper's smaller maxima suggest a smoother
  disturbance in its simulation. (2) ABLSMC with `G` spends 1.46x the paper's ‖u1‖2 and tracks twice
  as well; `G_Ts` matches ‖u1‖2 (0.96x) but tracks 1.6x worse: no single reading of dy/du matches
  both. (3) Table 4 on the simulated rig: with the paper's paths (75)-(76) taken as output
  disturbances, pump 1 feeds tank 2's reading with DC gain 0.0499/0.0202 = 2.47 cm/V; once tank 1
  is at 10 cm (u1 ~ 2.9 V) the disturbance alone exceeds yr2 = 5 cm and no pump voltage >= 0 can
  bring tank 2 down: its ss_eRMS is set by the model, not the controller. The default job
  couples the tanks through a physical orifice instead, its coefficient fitted to (75)-(76)
  about (10, 5) cm and bounded so that tank 2 stays holdable (docs/coupling.md); every law then
  tracks tank 2. Tank 1's ss_eRMS is dominated by the square wave of (80), whose 6 cm steps
  saturate the 0-12 V pumps.
- **Not reproduced**: the Besnard et al. observer (not specified in the paper) and the real rig
  itself (Table 4 is the real rig; here it is the simulated rig running the same profiles).
"""


# ---- tables ------------------------------------------------------------------------------------

def _ratio(a: float, b: float | None) -> str:
    return f"{a / b:.3f}" if b else "-"


def _paper_cell(v: float | None, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"  # the paper has no figure (PI)


def _label(kind: str) -> str:
    return LABEL.get(kind) or controllers.law(kind).title  # a plugin law: its own title


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "reproduction")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    paper = _paper()
    md: list[str] = []
    figs: list[str] = []

    def say(line: str = "") -> None:
        print(line, flush=True)
        md.append(line)

    say("# Reproduction of Gandikota & Das (2019) with rigd")
    say()
    say("Regenerate: `.venv/bin/python tools/reproduce.py` (writes this file and the PNGs).")
    say()

    # Table 1
    t1 = table1()
    p1 = paper["table1_do_erms"]
    say("## Table 1: observer ERMS (23), 1000 samples at 0.1 s")
    say()
    say("Disturbances chosen here (the paper only draws them): sinusoidal `2 sin(0.2 t)`, "
        "square `2 square(2 pi t / 25)` (MATLAB square: +1 on the first half period). "
        "The Besnard et al. observer is not specified in the paper, so only its published "
        "figure is quoted.")
    say()
    say("| estimating | disturbance | rigd DO | paper DO | ratio | paper Besnard DO |")
    say("|---|---|---|---|---|---|")
    for (which, name), (e, _) in t1.items():
        ref = p1["estimating_d" if which == "d" else "estimating_dx"][name]
        say(f"| {which} | {name} | {e:.4f} | {ref['proposed']:.4f} | "
            f"{_ratio(e, ref['proposed'])} | {ref['besnard']:.4f} |")
    say()
    if not args.no_plots:
        figs += plot_table1(t1, out)

    # Table 3
    p3 = paper["table3_simulation"]
    say("## Table 3: simulation scenario (77)-(79), tank 1, 1 kHz, virtual clock")
    say()
    say("`rigd --config config/paper-table3.toml --set controller.kind=K`; ‖u1‖2 sampled at "
        "0.1 s over 0-150 s, ss_eRMS over 10-150 s. `t(max abs(u))` is when max abs(u1) occurs.")
    say()
    say("| controller | dy/du | ‖u1‖2 | paper | ratio | max abs(u1) | paper | ratio | t(max abs(u)) s "
        "| ss_eRMS | paper | ratio | sqrt(int u^2 dt) | TV(u) @0.1 s | TV(u) @1 kHz |")
    say("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    table3_runs = {}
    t3_results = {}
    for kind in KINDS:
        variants = DYDU if kind == "ablsmc" else [(None, None)]
        for dydu, val in variants:
            sets = [f"controller.kind={kind}"]
            if dydu:
                sets += [f"controller.ablsmc.dydu={dydu}", f"controller.ablsmc.dydu_value={val}"]
            s, rec = _run(ROOT / "config" / "paper-table3.toml", sets, every=20)
            t = s["tanks"][0]
            umax, tmax = rec.umax, rec.tmax
            ref = p3.get(kind, {})
            label = dydu + (f"={val:g}" if dydu == "constant" else "") if dydu else "-"
            say(f"| {_label(kind)} | {label} | {t['u_norm2']:.2f} | "
                f"{_paper_cell(ref.get('u1_norm2'), 2)} | "
                f"{_ratio(t['u_norm2'], ref.get('u1_norm2'))} | {umax:.2f} | "
                f"{_paper_cell(ref.get('u1_max'), 2)} | {_ratio(umax, ref.get('u1_max'))} | "
                f"{tmax:.2f} | {t['ss_erms']:.4f} | {_paper_cell(ref.get('ss_erms'), 4)} | "
                f"{_ratio(t['ss_erms'], ref.get('ss_erms'))} | "
                f"{t['u_energy']:.2f} | {t['u_tv']:.1f} | {t['u_tv_rate']:.1f} |")
            t3_results[(kind, dydu)] = (s, rec)
            if dydu in (None, "G"):
                table3_runs[kind] = (s, rec)
    say()
    # which dy/du fits best: distance of (norm, max, ss) ratios from 1, in log terms
    fit = {}
    for dydu, val in DYDU:
        s, _ = t3_results[("ablsmc", dydu)]
        t, ref = s["tanks"][0], p3["ablsmc"]
        fit[dydu] = math.sqrt(sum(math.log(a / b) ** 2 for a, b in (
            (t["u_norm2"], ref["u1_norm2"]), (t["ss_erms"], ref["ss_erms"]))))
    best = min(fit, key=fit.get)
    say("ABLSMC dy/du fit to the paper (RMS of log-ratios of ‖u1‖2 and ss_eRMS; 0 = exact): "
        + ", ".join(f"{k}: {v:.3f}" for k, v in fit.items()) + f". Best: **{best}**.")
    say()
    if not args.no_plots:
        figs += plot_runs(table3_runs, out, "fig08-15_simulation", 1,
                          "Simulation (77)-(79)")

    say("### Effect of the loop rate on Table 3 (same scenario at 100 Hz)")
    say()
    say("| controller | ‖u1‖2 @1 kHz | ‖u1‖2 @100 Hz | ss_eRMS @1 kHz | ss_eRMS @100 Hz |")
    say("|---|---|---|---|---|")
    for kind in KINDS:
        fast = t3_results[(kind, "G" if kind == "ablsmc" else None)][0]["tanks"][0]
        slow, rec = _run(ROOT / "config" / "paper-table3.toml",
                         [f"controller.kind={kind}", "loop.rate_hz=100"], every=1000)
        slow = slow["tanks"][0]
        say(f"| {_label(kind)} | {fast['u_norm2']:.2f} | {slow['u_norm2']:.2f} | "
            f"{fast['ss_erms']:.4f} | {slow['ss_erms']:.4f} |")
    say()

    # Table 4 (simulated coupled rig)
    p4 = paper["table4_real_time"]
    for mode, path, note in (
            ("orifice", None, "the default job: a physical inter-tank orifice calibrated "
             "against (75)-(76) (docs/coupling.md), valve opened at 179 s (config/sim.toml)"),
            ("paths", ROOT / "config" / "sim-paths.toml", "the paper's coupling paths (75)-(76) "
             "as output disturbances, valve opened at 179 s (config/sim-paths.toml)")):
        say(f"## Table 4 columns on the simulated rig: (80)-(81), both tanks, 100 Hz; {note}")
        say()
        say("| controller | ‖u1‖2 | paper | ratio | ‖u2‖2 | paper | ratio | ss_eRMS 1 | paper "
            "| ratio | ss_eRMS 2 | paper | ratio |")
        say("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        runs = {}
        for kind in KINDS:
            s, rec = _run(path, [f"controller.kind={kind}"], every=10)
            a, b = s["tanks"]
            ref = p4.get(kind)
            cells = []
            for got, key, i in ((a, "u_norm2", 0), (b, "u_norm2", 1), (a, "ss_erms", 0),
                                (b, "ss_erms", 1)):
                paper = ref[key][i] if ref else None
                cells += [f"{got[key]:.{2 if key == 'u_norm2' else 4}f}",
                          _paper_cell(paper, 2 if key == "u_norm2" else 4),
                          _ratio(got[key], paper)]
            say(f"| {_label(kind)} | " + " | ".join(cells) + " |")
            runs[kind] = (s, rec)
        say()
        if not args.no_plots:
            figs += plot_runs(runs, out, f"fig16-27_realtime_{mode}", 2,
                              f"Real-time profile (80)-(81), simulated rig, coupling {mode}")

    say(CHOICES)
    (out / "REPORT.md").write_text("\n".join(md) + "\n")
    print(f"\nwrote {out / 'REPORT.md'} and {len(figs)} figure(s): {', '.join(figs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
