"""A study's row configs as its checks and workers load them: the base text parsed once and each
--set once (rigd.config.loader keeps them), every row still its own config, equal to the same
file and --sets loaded from disk with nothing kept; one row's overrides (an array it sets, then
indexes) never reach the next row's; a --set that is no string (argparse's `--set=--`) is
refused in one line. Real processes: a fresh interpreter each."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "config" / "studies" / "robustness.toml"


def _py(code: str) -> dict:
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                       text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


def test_each_row_config_equals_the_file_loaded_with_its_sets():
    got = _py(f"""
        import json
        from rigd.config import load, loads
        from rigd.config import compose, loader
        from rigd.study import plan
        st = plan.load({str(STUDY)!r}, check_rows=False)
        rows = st.rows[:12] + st.rows[:2]  # the first two again: from what is kept
        kept = [st.config(r).model_dump_json() for r in rows]
        loader._kept = None
        loader._parse_set.cache_clear()
        disk = []
        for r in rows:  # from the file: compose.read, no text kept
            disk.append(load(st.base_path, list(r.sets)).model_dump_json())
            loader._parse_set.cache_clear()
            compose._parsed.cache_clear()
        print(json.dumps({{"kept": kept, "disk": disk, "kinds": [r.cell["controller.kind"]
                                                              for r in rows]}}))
    """)
    assert got["kept"] == got["disk"]
    kinds = [json.loads(c)["controller"]["kind"] for c in got["kept"]]
    assert kinds == got["kinds"] and len(set(got["kept"][:12])) == 12


def test_one_rows_overrides_never_reach_the_next():
    got = _py("""
        import json
        from pathlib import Path
        from rigd.config import ConfigError, loads
        text = Path("config/sim.toml").read_text()
        def w(sets):
            return loads(text, sets, "config/sim.toml").metrics.window_s
        out = {"a": w(["metrics.window_s=[40.0, 60.0]", "metrics.window_s[0]=10.0"]),
               "b": w(["metrics.window_s=[40.0, 60.0]"]),
               "kind": loads(text, ["controller.kind=asmc"], "x").controller.kind}
        out["base"] = loads(text, [], "x").controller.kind
        try:
            loads(text, ["loop.rate_hz=-1.0"], "config/sim.toml")
        except ConfigError as exc:
            out["bad"] = str(exc)
        out["after"] = loads(text, [], "config/sim.toml").loop.rate_hz
        print(json.dumps(out))
    """)
    assert got["a"] == [10.0, 60.0] and got["b"] == [40.0, 60.0]
    assert got["kind"] == "asmc" and got["base"] == "ablsmc"
    assert "loop.rate_hz" in got["bad"] and got["after"] == 100.0


def test_a_set_of_only_dashes_is_a_one_line_error():
    """argparse hands `--set=--` over as [] (it drops the "--"): exit 2, no traceback."""
    p = subprocess.run([sys.executable, "-m", "rigd", "check", "--set=--"], capture_output=True,
                       text=True, cwd=ROOT, timeout=60)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "--set --: expected KEY.PATH=VALUE" in p.stderr
