"""docs/contributing.md's worked example is real: the page holds the example module verbatim,
and the daemon runs it both ways a law is added, as a plugin (one entry point, a dist-info on
a child process's sys.path) and as a built-in (one line in the registry's BUILTIN)."""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

from rigd.logs.parts import read_log

from support.fakes import plugin_dist

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "docs" / "examples" / "rigd_pff.py"
RUN = ["--config", str(ROOT / "config" / "sim.toml"), "--set", "controller.kind=pff",
       "--set", "controller.pff.kp=3", "--json", "--duration", "120"]


def test_the_guide_shows_the_example_verbatim():
    page = (ROOT / "docs" / "contributing.md").read_text()
    m = re.search(r"<!-- example: docs/examples/rigd_pff.py -->\n```python\n(.*?)```", page,
                  re.S)
    assert m and m.group(1) == EXAMPLE.read_text()


def _daemon(args: list[str], tmp_path, path: str, code: tuple[str, ...] = ("-m", "rigd")):
    """The daemon in a child process with `path` first on its sys.path."""
    return subprocess.run([sys.executable, *code, *args], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300,
                          env={**os.environ, "PYTHONPATH": f"{path}:{ROOT}"})


def test_a_plugin_law_runs_through_its_entry_point(tmp_path):
    plugin_dist(tmp_path, "rigd_pff", "LAW", EXAMPLE.read_text(), group="rigd.controllers")
    log = tmp_path / "pff.mcap"
    p = _daemon([*RUN, "--log", str(log)], tmp_path, str(tmp_path))
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["controller"] == "pff" and s["ticks"] == 12001
    samples = read_log(log).samples
    assert math.isfinite(samples["u_ff1"][-1]) and samples["u_ff2"][-1] > 0.0  # its fields
    assert math.isnan(samples["beta"][-1])  # and the others', NaN while it runs
    bad = _daemon(["check", "--config", str(ROOT / "config" / "sim.toml"), "--set",
                   "controller.pff.kp=-1"], tmp_path, str(tmp_path))
    assert bad.returncode == 2 and "controller.pff.kp" in bad.stderr  # its own model checks
    unknown = _daemon(["check", "--set", "controller.kind=nope"], tmp_path, str(tmp_path))
    assert unknown.returncode == 2 and "'pff'" in unknown.stderr  # a known kind now


def test_a_builtin_law_is_one_registry_line(tmp_path):
    code = ("import sys; from rigd.control import controllers; "
            "controllers.BUILTIN['pff'] = 'rigd_pff:LAW'; "  # the one line
            "from rigd.cli import main; sys.exit(main(sys.argv[1:]))")
    where = tmp_path / "examples"  # the example as its reader has it, imported from a copy:
    where.mkdir()  # importing it from docs/examples/ would write its bytecode into docs/
    (where / EXAMPLE.name).write_text(EXAMPLE.read_text())
    p = _daemon([*RUN, "--no-log"], tmp_path, str(where), code=("-c", code))
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["controller"] == "pff" and s["tanks"][0]["ss_erms"] < 2.0
