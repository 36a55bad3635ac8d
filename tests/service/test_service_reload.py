"""SIGHUP reloads the config into a running daemon (a real process on the wall clock): the live
keys take effect between two ticks through the live command path (a reference by set_reference,
the active law's gains by set_gains, the log's retention, the Rerun mode and a safety threshold
by the internal retune: each an event by SIGHUP), the others are refused with an event and the
run goes on; a config that no longer validates changes nothing."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from rigd.logs.parts import read_logs

ROOT = Path(__file__).resolve().parents[2]

BASE = """
[rig]
duration_s = "forever"
[loop]
clock = "wall"
[open_loop]
until_s = 1.0
[log]
path = "{log}"
split_s = 2.0
{log_extra}
[controller.ablsmc]
C = {C}
[reference]
tank1 = {ref}
{extra}
"""


def write(cfg: Path, tmp: Path, C=0.7, ref='{ kind = "constant", value = 6.0 }', extra="",
          log_extra="") -> None:
    cfg.write_text(BASE.format(log=tmp / "run.mcap", C=C, ref=ref, extra=extra,
                               log_extra=log_extra))


def wait_for(path_fn, timeout_s=60.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if path_fn():
            return True
        time.sleep(0.1)
    return False


def test_sighup_applies_live_keys_refuses_the_rest_and_survives_a_bad_file(tmp_path):
    cfg = tmp_path / "lab.toml"
    write(cfg, tmp_path)
    rrd = tmp_path / "live.rrd"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RERUN_ANALYTICS": "off"}
    p = subprocess.Popen([sys.executable, "-m", "rigd", "--config", str(cfg), "--json"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    d = tmp_path / "run"
    try:
        assert wait_for(lambda: (d / "run-00001.mcap").exists()), "the run did not get going"
        # live: the reference, the gains, retention and the Rerun mode; not: the loop rate
        write(cfg, tmp_path, C=1.3, ref='{ kind = "constant", value = 8.0 }',
              extra=f'[rerun]\nmode = "save:{rrd}"\n', log_extra="keep_files = 3")
        text = cfg.read_text().replace('clock = "wall"', 'clock = "wall"\nrate_hz = 50.0')
        cfg.write_text(text)
        p.send_signal(signal.SIGHUP)
        if not wait_for(rrd.exists, 60):
            p.kill()
            raise AssertionError(f"the new Rerun mode never started:\n{p.communicate()[1][-3000:]}")
        time.sleep(3.0)
        cfg.write_text(text.replace("C = 1.3", "C = -5"))  # invalid: C > 0
        p.send_signal(signal.SIGHUP)
        time.sleep(2.0)
        # a safety threshold, live: the tanks have filled above the new level_high (the
        # references lowered with it: a reference beyond level_high is refused)
        low = text.replace("value = 8.0 }", "value = 0.4 }\ntank2 = 0.4")
        cfg.write_text(low + "[safety]\nlevel_high = 0.5\n")
        p.send_signal(signal.SIGHUP)
        try:
            out, err = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
            raise AssertionError(f"no trip within 60 s of the last reload:\n{err[-3000:]}")
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 4, err[-3000:]  # the retuned high-level check tripped
    summary = json.loads(out)
    assert "level_high" in summary["stop_reason"]
    ev = {}
    for e in summary["events"]:  # the run's own events, all kept (fewer than rigd.runtime.events' cap)
        ev.setdefault(e["code"], []).append((e["t"], e["message"]))
    (t_reload, queued), (_, queued2) = ev["reloaded"]
    for key in ("reference.tank1.value", "controller.ablsmc.C", "log.keep_files", "rerun.mode"):
        assert key in queued
    assert "safety.level_high" in queued2 and "loop.rate_hz" not in queued + queued2
    assert all("loop.rate_hz" in m for _, m in ev["reload_refused"])
    assert len(ev["reload_refused"]) == 2  # each reload that saw it
    assert "controller.ablsmc.C" in ev["reload_failed"][0][1]
    # each change took the live command path, by SIGHUP, at the tick that applied it
    (t_ref, m_ref), (t_low, _) = ev["cmd_set_reference"][:2]  # the first reload's, the last's
    assert m_ref.startswith("by SIGHUP: ") and '"tank":1' in m_ref and '"value":8.0' in m_ref
    ((t_gains, m_gains),) = ev["cmd_set_gains"]
    assert m_gains == 'by SIGHUP: {"gains":{"C":1.3},"reset":false}'
    (t_rt, m_rt), (_, m_rt2) = ev["cmd_retune"]
    assert m_rt.startswith("by SIGHUP: ") and '"log.keep_files":3' in m_rt and "rerun.mode" in m_rt
    assert '"safety.level_high":0.5' in m_rt2 and "keep_files" not in m_rt2
    assert t_reload < t_ref == t_gains == t_rt  # one tick, after the queue (a loaded machine
    # may take a while between the signal and the queue, and the loop skips late ticks)
    assert "command_rejected" not in ev
    (log,) = read_logs([str(d)])  # what retention kept: the last 3 files, after the reload
    assert len(sorted(d.glob("*.mcap"))) == 3  # keep_files = 3, applied live
    s = log.samples
    after = s[(s["t"] >= t_ref) & (s["t"] < t_low)]
    assert len(after) > 100 and np.all(after["yr1"] == 8.0)  # was 6.0 in the file at start
    # sigma = C e (27), C retuned live; any nonzero error shows it (retention keeps the last
    # 6 s: on a loaded machine the reference's transient may be gone, the level at 8.0 +- tiny)
    e = after["y1"] - after["yr1"]
    seen = (e != 0.0) & after["closed_loop"]
    assert seen.any() and np.allclose(after["sigma1"][seen] / e[seen], 1.3)
    assert np.all(np.diff(s["seq"]) == 1)
    assert rrd.stat().st_size > 0  # a real Rerun recording, begun by the reload


def test_a_refused_key_does_not_ride_along_with_a_live_one():
    from rigd.config import load
    from rigd.service.reload import changes, merged

    old = load(None)
    new = load(None, ["controller.kind='asmc'", "controller.ablsmc.C=2.0", "safety.watchdog_s=2",
                      "safety.level_high=20", "log.keep_files=3", "log.compression='lz4'",
                      "loop.rate_hz=50"])
    ok, refused = changes(old, new)
    assert ok == ["controller.ablsmc.C", "log.keep_files", "safety.level_high"]
    assert refused == ["controller.kind", "log.compression", "loop.rate_hz", "safety.watchdog_s"]
    m = merged(old, new, ok)
    assert m.controller.kind == "ablsmc" and m.controller.ablsmc.C == 2.0
    assert m.safety.level_high == 20 and m.safety.watchdog_s == old.safety.watchdog_s
    assert m.log.keep_files == 3 and m.log.compression == old.log.compression
    assert m.loop == old.loop
