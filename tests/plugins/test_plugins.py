"""One registry for laws and drivers (rigd.plugins.Registry): a third-party law and driver,
installed-style (a dist-info on a child process's sys.path, nothing in the venv), run in a
real daemon side by side; a broken entry point of either sort is refused the same way, in one
line naming it, exit 2, and an unknown kind lists the known ones, plugins included."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from support.fakes import echo_driver, plugin_dist

ROOT = Path(__file__).resolve().parents[2]
LAW = ROOT / "docs" / "examples" / "rigd_pff.py"


def _rigd(args: list[str], where: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": f"{where}:{ROOT}"}
    return subprocess.run([sys.executable, "-m", "rigd", *args], capture_output=True,
                          text=True, env=env, cwd=where, timeout=300)


def test_a_plugin_law_drives_a_plugin_driver(tmp_path):
    plugin_dist(tmp_path, "rigd_pff", "LAW", LAW.read_text(), group="rigd.controllers")
    echo_driver(tmp_path)
    (tmp_path / "both.toml").write_text(
        '[rig]\ntanks = 1\n[open_loop]\nuntil_s = 0\nu = [0]\n[controller]\nkind = "pff"\n'
        '[driver]\nkind = "echo_daq"\nlevel_cm = 4.0\n')
    p = _rigd(["--config", "both.toml", "--duration", "2", "--json", "--no-log"], tmp_path)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["controller"] == "pff" and s["ticks"] == 201
    unknown = _rigd(["check", "--set", "driver.kind=nope"], tmp_path)
    assert unknown.returncode == 2, unknown.stderr
    assert "unknown driver kind 'nope'; known: sim, serial, modbus, can, echo_daq" in unknown.stderr
    unknown = _rigd(["check", "--set", "controller.kind=nope"], tmp_path)
    assert unknown.returncode == 2 and "'pff'" in unknown.stderr, unknown.stderr


BROKEN = [  # (group, source of the entry point's module, what the one-line error says)
    ("rigd.drivers", "raise ImportError('no such vendor library')",
     "does not load: ImportError: no such vendor library"),
    ("rigd.controllers", "raise ImportError('no such vendor library')",
     "does not load: ImportError: no such vendor library"),
    ("rigd.drivers", "BAD = 42", "gives a builtins.int, not a subclass of "
     "rigd.drivers.base.Driver of that kind"),
    ("rigd.controllers", "BAD = 42", "gives a builtins.int, not a "
     "rigd.control.controllers.base.Law of that kind"),
    ("rigd.drivers", "from rigd.drivers.base import Driver\n"
     "class BAD(Driver):\n    kind = 'bad'\n",
     "gives rigd_bad.BAD: its config_model is not a pydantic model with a `kind` field"),
    ("rigd.drivers", "from rigd.drivers.sim.driver import SimDriver as BAD",
     "gives rigd.drivers.sim.driver.SimDriver, not a subclass"),  # its kind is "sim", not "bad"
    ("rigd.controllers", "class Hostile:\n    def __repr__(self): raise RuntimeError('x')\n"
     "    @property\n    def kind(self): raise RuntimeError('no kind\\nsecond line')\n"
     "BAD = Hostile()", "gives a rigd_bad.Hostile, not a rigd.control.controllers.base.Law"),
    ("rigd.drivers", "raise RuntimeError('line one\\nline two')",
     "does not load: RuntimeError: line one\\nline two"),  # one line: say() escapes it
]


@pytest.mark.parametrize("group, source, says", BROKEN)
def test_a_broken_entry_point_is_one_line_naming_it(tmp_path, group, source, says):
    plugin_dist(tmp_path, "rigd_bad", "BAD", source, group=group)
    p = _rigd(["check"], tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"kind 'bad': its entry point rigd_bad:BAD (group {group})" in p.stderr
    assert says in p.stderr
