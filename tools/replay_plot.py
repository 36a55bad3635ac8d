"""Make docs/images/replay-plot.png, the picture of `rigd replay --plot` in docs/logging.md:
300 s of the default job (config/sim.toml) with scheduled marks, a reference change and a
switch to PI, drawn by rigd.logs.plot as `rigd replay LOG --plot OUT` draws it, at 80 dpi so
the page stays light.

    .venv/bin/python tools/replay_plot.py [OUT.png]
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "images" / "replay-plot.png"
SCHEDULE = """
[[commands]]
at_s = 20.0
method = "mark"
params = { note = "pumps primed" }
[[commands]]
at_s = 120.0
method = "set_reference"
params = { tank = 2, signal = 7.0, rate_cm_s = 0.2 }
[[commands]]
at_s = 150.0
method = "mark"
params = { note = "valve opens next" }
[[commands]]
at_s = 230.0
method = "switch_controller"
params = { kind = "pi" }
"""


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else OUT
    sys.path.insert(0, str(ROOT))
    from rigd import logs
    from rigd.logs.plot import plot

    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "schedule.toml").write_text(SCHEDULE)
        log = Path(d) / "demo.mcap"
        subprocess.run([sys.executable, "-m", "rigd", "--config", str(ROOT / "config/sim.toml"),
                        "--config", str(Path(d) / "schedule.toml"), "--duration", "300",
                        "--log", str(log)], check=True, timeout=600, stdout=subprocess.DEVNULL)
        run = logs.load(log)
        out.parent.mkdir(parents=True, exist_ok=True)
        plot([run], str(out), window=run.summary()["ss_window_s"], dpi=80)
    print(f"{out}: {out.stat().st_size / 1000:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
