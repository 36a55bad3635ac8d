"""Every law's run summary on the reference cases, as stored in tests/data/summaries.json: the
tank metrics, the tick count and the ending, floats as float.hex so equal means the same bits.
tests/control/test_summaries.py runs the cases, compiled and pure, against the stored file.

The file was generated from the reference revision 34a70f5 (the last revision before the
numerics were single-sourced), in a checkout of it, with this module run from this one:

    git worktree add ../base 34a70f5   # with its own .venv, then tools/compile.py there
    cd ../base && PYTHONPATH=. .venv/bin/python ../rigd/tests/support/summaries.py --regenerate

(run from that checkout, with its rigd first on the path, so the cases run its code and its
configs; the file is written beside this module's tests/). Without --regenerate it prints the
cases' summaries as JSON with how the tick ran (rigd.accel.status): what the test compares.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "data" / "summaries.json"
DEFAULT_S = 190.0  # of the default job's 980 s: past the valve opening (179 s), fast in pure
NOISE_LAG = ["driver.tanks[0].noise_std=0.05", "driver.pump.lag_s=0.2"]  # 0.05 cm, 0.2 s


def cases(kinds: tuple[str, ...]) -> dict[str, tuple[str, list[str]]]:
    """name -> (config, --set items): every law's default job and the same with sensor noise
    and pump lag, and Table 3's ASMC (the paper's scenario, all 150 s at 1 kHz)."""
    out = {}
    for kind in kinds:
        base = [f"controller.kind={kind}", f"rig.duration_s={DEFAULT_S}"]
        out[f"{kind} default"] = ("config/sim.toml", base)
        out[f"{kind} noise+lag"] = ("config/sim.toml", base + NOISE_LAG)
    out["asmc table3"] = ("config/paper-table3.toml", ["controller.kind=asmc"])
    return out


def _exact(v: object) -> object:
    return v.hex() if isinstance(v, float) else v


def summary(res) -> dict:
    """The part of a RunResult a single-sourcing must not move, every float as float.hex."""
    return {"ticks": res.ticks, "exit_code": res.exit_code, "stop_reason": res.stop_reason,
            "tanks": [{k: _exact(v) for k, v in t.result().items()} for t in res.tanks]}


def run(names: list[str] | None = None) -> dict[str, dict]:
    """The named cases' summaries (all: None), each run on the virtual clock with no log."""
    from rigd.config import load
    from rigd.control import controllers
    from rigd.run import execute

    out = {}
    for name, (path, sets) in cases(controllers.kinds()).items():
        if names is None or name in names:
            cfg = load(path, [*sets, "log.enabled=false", "loop.clock=virtual"])
            _, res = execute(cfg, progress=False, handle_signals=False)
            out[name] = summary(res)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regenerate", action="store_true",
                    help=f"write every case's summary to {DATA.relative_to(DATA.parents[2])}")
    ap.add_argument("names", nargs="*", help="cases to run (default: all)")
    args = ap.parse_args(argv)
    got = run(args.names or None)
    if args.regenerate:
        DATA.parent.mkdir(exist_ok=True)
        DATA.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
        print(f"summaries: wrote {len(got)} cases to {DATA}")
        return 0
    from rigd import accel

    print(json.dumps({"status": accel.status(), "cases": got}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
