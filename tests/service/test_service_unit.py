"""The shipped systemd unit: what it promises (notify, watchdog, which exits never restart) and
`systemd-analyze verify` on it (CI installs systemd and sets RIGD_REQUIRE_SYSTEMD=1, so a
missing tool fails there instead of skipping)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rigd.errors import EXIT_SAFETY, EXIT_USAGE

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "config" / "systemd" / "rigd.service"


def keys(text: str) -> dict[str, list[str]]:
    """KEY -> every value it is given (systemd keys may repeat, e.g. DeviceAllow)."""
    out: dict[str, list[str]] = {}
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith(("#", "[")):
            k, _, v = line.partition("=")
            out.setdefault(k, []).append(v)
    return out


def test_the_unit_promises_notify_watchdog_and_no_restart_after_usage_or_safety():
    k = keys(UNIT.read_text())
    assert k["Type"] == ["notify"] and k["NotifyAccess"] == ["main"]
    assert k["WatchdogSec"] and k["Restart"] == ["on-failure"]
    assert set(k["RestartPreventExitStatus"][0].split()) == {str(EXIT_USAGE), str(EXIT_SAFETY)}
    assert k["ExecReload"] == ["/bin/kill -HUP $MAINPID"]
    assert "--resume" in k["ExecStart"][0] and k["KillMode"] == ["mixed"]
    assert k["NoNewPrivileges"] == ["yes"] and k["ProtectSystem"] == ["strict"]


def test_the_unit_has_file_descriptors_for_every_api_budget_at_its_most():
    from rigd.api.config import ApiConfig
    from rigd.api.server import fds_needed

    most = {n: f.metadata for n, f in ApiConfig.model_fields.items()
            if n in ("max_clients", "max_pending", "web_max_connections")}
    cfg = ApiConfig(web_port=0, **{n: next(m.le for m in meta if hasattr(m, "le"))
                                   for n, meta in most.items()})
    limit = int(keys(UNIT.read_text())["LimitNOFILE"][0])
    assert limit >= 2 * fds_needed(cfg), (limit, fds_needed(cfg))  # headroom: twice the most


def test_systemd_analyze_verifies_the_unit(tmp_path):
    tool = shutil.which("systemd-analyze")
    if tool is None:
        if os.environ.get("RIGD_REQUIRE_SYSTEMD") == "1":
            pytest.fail("RIGD_REQUIRE_SYSTEMD=1 but systemd-analyze is not installed")
        pytest.skip("systemd-analyze is not installed (Debian package systemd)")
    venv = Path(sys.executable).with_name("rigd")
    rigd = str(venv) if venv.exists() else shutil.which("rigd") or "/bin/true"
    # verify checks that ExecStart's program exists: this checkout's rigd stands in for /opt's
    # (tests/service/test_install.py verifies the unit as shipped, against a real install in /opt)
    unit = tmp_path / "rigd.service"
    unit.write_text(UNIT.read_text().replace("/opt/rigd/bin/rigd", rigd))
    p = subprocess.run([tool, "verify", str(unit)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and not p.stderr.strip() and not p.stdout.strip(), p.stderr
    bad = tmp_path / "bad.service"  # the check can fail: a misspelt key is reported
    bad.write_text(unit.read_text().replace("Type=notify", "Tpe=notify"))
    p = subprocess.run([tool, "verify", str(bad)], capture_output=True, text=True, timeout=120)
    assert "Unknown key" in p.stderr
