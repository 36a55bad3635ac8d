"""The offline tools never touch a live daemon's state: run in the service's working directory,
beside its state file and log directory, `replay --as`, `identify`, `study` and `tune` leave
every byte of both as it was, and the service's next `--resume` starts.

The service is the simulated rig run as the unit runs it (`--resume`, a state file written
every second and at the stop, its logs in ./runs); its log was recorded with `--resume`, so
that log's config carries [state] resume = true into replay --as, and the study's base is the
service's own config."""

import hashlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "config" / "sim.toml"
SERVICE = ["--config", "svc.toml", "--resume", "--duration", "60"]


def _rigd(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rigd", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout,
                          env={k: v for k, v in os.environ.items() if k != "RIGD_LOG_DIR"})


def _tree(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


def test_replay_as_identify_study_and_tune_leave_the_service_state_and_logs_alone(tmp_path):
    (tmp_path / "svc.toml").write_text(SIM.read_text()
                                       + '\n[state]\nevery_s = 1.0\n[log]\ndir = "runs"\n')
    for _ in range(2):  # the first start is fresh (no state yet), the second resumes
        p = _rigd(SERVICE, tmp_path)
        assert p.returncode == 0, p.stderr
    state = tmp_path / "runs" / "rigd-state.json"
    assert state.is_file(), sorted(map(str, tmp_path.rglob("*")))
    logs = sorted((tmp_path / "runs").rglob("*.mcap"))
    assert len(logs) == 2, logs
    before = _tree(tmp_path / "runs")
    study = tmp_path / "study.toml"
    study.write_text(textwrap.dedent(f"""
        [study]
        base = "{tmp_path / 'svc.toml'}"
        set = ["rig.duration_s=60", "metrics.window_s=[40.0, 60.0]", "state.resume=true"]
        [[grid]]
        key = "controller.kind"
        values = ["ablsmc", "pi"]
        [random]
        samples = 1
        seed = 7
        [[random.vary]]
        key = "driver.tanks[0].k_odd"
        dist = "uniform"
        low = 0.9
        high = 1.1
        relative = true
        [tune]
        trials = 2
        seed = 3
        cost = {{ ss_erms = 1.0 }}
        holdout = {{ samples = 1, seed = 99 }}
        [tune.space.asmc]
        C = {{ low = 0.02, high = 0.5 }}
        """))
    log = str(logs[-1].relative_to(tmp_path))
    offline = {
        "replay --as": ["replay", log, "--as", "pi"],
        "identify": ["identify", log],
        "study": ["study", "--config", str(study), "--out", str(tmp_path / "st"),
                  "--jobs", "1"],
        "tune": ["tune", "--config", str(study), "--controller", "asmc", "--out",
                 str(tmp_path / "tu"), "--jobs", "1"],
    }
    for name, args in offline.items():
        p = _rigd(args, tmp_path)
        assert p.returncode == 0 and "Traceback" not in p.stderr, (name, p.stderr)
        assert _tree(tmp_path / "runs") == before, f"{name} changed the service's files"
        if name == "tune":  # a study file with a law grid: the named law on the same plants
            assert "grid over controller.kind is left out" in p.stderr, p.stderr
    again = _rigd(SERVICE, tmp_path)
    assert again.returncode == 0, again.stderr  # the service resumes from its own state
    (newest,) = set((tmp_path / "runs").rglob("*.mcap")) - set(logs)
    shown = _rigd(["replay", "--json", str(newest)], tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert "resumed" in [e["code"] for e in json.loads(shown.stdout)["events"]]
