"""A long unattended run (the CI test's 2 minutes, for longer): the daemon as a real process,
running forever with a split log, retention and a state file, until this tool stops it with
SIGTERM. Every `--every` seconds it prints the daemon's resident memory, the number of log
files and the state file's age; at the end, that the kept files' seq has no gap, what the index
says was deleted, and the summary's memory figures.

    .venv/bin/python -m benchmarks soak-service --minutes 60             # wall clock, 100 Hz
    .venv/bin/python -m benchmarks soak-service --minutes 10 --virtual   # a simulated day or more

On the virtual clock rig time runs as fast as the machine allows, so a few minutes cover a
simulated day: memory must stay flat however long the run is.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import ROOT
from rigd.logs.parts import read_logs


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--virtual", action="store_true", help="virtual clock, as fast as possible")
    ap.add_argument("--every", type=float, default=30.0, help="seconds between report lines")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        split_s = 3600.0 if args.virtual else 60.0
        sets = [f"loop.clock='{'virtual' if args.virtual else 'wall'}'", "loop.progress_s=0",
                f"log.path='{d / 'soak.mcap'}'", f"log.split_s={split_s}", "log.keep_files=6",
                "state.every_s=5", f"state.path='{d / 'state.json'}'"]
        cmd = [sys.executable, "-m", "rigd", "--duration", "forever", "--json"]
        for s in sets:
            cmd += ["--set", s]
        p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
        start = time.monotonic()
        end = start + args.minutes * 60
        print("| wall [min] | rig time [h] | RSS [MB] | files | state age [s] |")
        print("|---|---|---|---|---|")
        try:
            while time.monotonic() < end and p.poll() is None:
                time.sleep(min(args.every, max(0.0, end - time.monotonic())))
                st = d / "state.json"
                body = json.loads(st.read_text())["body"] if st.exists() else {}
                age = (time.time_ns() - body["written_ns"]) * 1e-9 if body else float("nan")
                files = len(list((d / "soak").glob("*.mcap")))
                print(f"| {(time.monotonic() - start) / 60:.1f} | "
                      f"{body.get('rig_time_s', 0) / 3600:.2f} | {rss_mb(p.pid):.1f} | {files} | "
                      f"{age:.1f} |", flush=True)
        finally:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
            out, _ = p.communicate(timeout=120)
        s = json.loads(out)
        (log,) = read_logs([str(d / "soak")])
        index = json.loads((d / "soak" / "index.json").read_text())
        gaps = int(np.count_nonzero(np.diff(log.samples["seq"]) != 1))
        print(f"\nexit {p.returncode}: {s['stop_reason']}; {s['ticks']} ticks, rig time "
              f"{s['rig_time_s'] / 3600:.2f} h; events {len(s['events'])} kept, "
              f"{s['events_omitted']} omitted; {len(index['files'])} files kept, "
              f"{len(index['deleted'])} deleted by retention; seq gaps in the kept files: {gaps}")
    return 0
