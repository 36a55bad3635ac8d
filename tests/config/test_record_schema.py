"""The log's record schema is kept in rigd/config/record_schema.json (generating it costs a
logged run ~0.2 s): the file is what the models give today, a run with the built-in laws and
drivers declares it, and a run with a plugin driver (a [driver] union the file does not know)
declares one generated live that names the plugin's kind. Each in a fresh interpreter."""

import json
import os
import subprocess
import sys
from pathlib import Path

from support.fakes import echo_driver

ROOT = Path(__file__).resolve().parents[2]
STORED = ROOT / "rigd" / "config" / "record_schema.json"


def _py(code: str, where: Path, extra_path: str = "", args: list[str] = ()) -> str:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (extra_path, str(ROOT)) if p)}
    p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env,
                       cwd=where, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def _same_pydantic() -> bool:
    """The installed pydantic is the one the file was generated with (a fresh install may
    bring a newer one, whose rendering of the models can differ: the run generates live)."""
    import pydantic

    return json.loads(STORED.read_text())["for"]["pydantic"] == pydantic.VERSION


def test_the_stored_schema_is_what_the_models_give(tmp_path):
    now = json.loads(_py("from rigd.config.record_schema import stored_text\n"
                         "print(stored_text(), end='')", tmp_path))
    stored = json.loads(STORED.read_text())
    regenerate = ("rigd/config/record_schema.json is not what the models give: regenerate it "
                  "with `.venv/bin/python -m rigd.config.record_schema` and commit it")
    assert {k: v for k, v in stored["for"].items() if k != "pydantic"} == \
        {k: v for k, v in now["for"].items() if k != "pydantic"}, regenerate
    if _same_pydantic():
        assert stored == now, regenerate


def _declared(where: Path, extra_path: str = "") -> tuple[dict, dict, bool]:
    """The schema a logged run (the daemon's log_meta) declares, the one generated now, and
    whether the stored file was read for it."""
    code = ("import json\nfrom rigd.build import log_meta\nfrom rigd.config import load\n"
            "from rigd.config import record_schema as rs\n"
            "read = []\n_orig = rs.Path.read_text\n"
            "def spy(self, *a, **k):\n    read.append(self == rs.STORED)\n"
            "    return _orig(self, *a, **k)\n"
            "rs.Path.read_text = spy\n"
            "declared = log_meta(load(None))['config_schema']\n"
            "print(json.dumps([declared, rs.generate(), any(read)]))\n")
    declared, live, read = json.loads(_py(code, where, extra_path))
    return declared, live, read


def test_a_run_with_the_builtin_registries_declares_the_stored_schema(tmp_path):
    """Read from the file under the pydantic it was made with; generated live under another."""
    declared, live, read = _declared(tmp_path)
    assert read  # the file is always looked at
    if _same_pydantic():
        assert declared == json.loads(STORED.read_text())["schema"] == live
    else:
        assert declared == live
    kinds = declared["properties"]["config"]["properties"]["driver"]["if"]["properties"]
    assert kinds["kind"]["enum"] == ["sim", "serial", "modbus", "can"]


def test_a_plugin_driver_gets_a_schema_generated_live_that_names_it(tmp_path):
    echo_driver(tmp_path)
    declared, live, _ = _declared(tmp_path, str(tmp_path))
    assert declared == live != json.loads(STORED.read_text())["schema"]
    kinds = declared["properties"]["config"]["properties"]["driver"]["if"]["properties"]
    assert kinds["kind"]["enum"] == ["sim", "serial", "modbus", "can", "echo_daq"]


def test_a_damaged_stored_file_is_generated_live(tmp_path):
    """A stored file that does not parse (a bad merge, a truncated install) costs the run the
    generation, not the run: the module reads another path here, the installed one untouched."""
    texts = ["{\"for\": ", "[]", "{\"for\": {}, \"schema\": 1}"]
    code = ("import json, sys\nfrom pathlib import Path\nimport rigd.config.schema\n"
            "from rigd.config import record_schema as rs\n"
            "live, out = rs.generate(), []\n"
            "for i, text in enumerate(json.loads(sys.argv[1])):\n"
            "    rs.STORED = Path(f'bad-{i}.json')\n    rs.STORED.write_text(text)\n"
            "    rs.record_schema.cache_clear()\n    out.append(rs.record_schema() == live)\n"
            "print(json.dumps(out))\n")
    assert json.loads(_py(code, tmp_path, args=[json.dumps(texts)])) == [True] * len(texts)
