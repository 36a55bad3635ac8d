"""The fault matrix: every injected fault x every supervisor policy, on the virtual clock,
judged from the MCAP log the run wrote. tests/safety/test_safety_matrix.py asserts it; run this file
to print the table docs/safety.md shows:

    .venv/bin/python -m tests.support.fault_matrix

Scenario: both tanks held at 10 and 5 cm by ABLSMC (started at those levels), 100 Hz, 60 s,
one fault at t = 20 s. Sensor faults last 5 s; pump faults, the leak and the failure last to the
end (a short pump fault is ridden out by the DO and never needs a trip).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


RATE_HZ = 100.0
AT_S = 20.0
DURATION_S = 60.0
BASE = [
    f"rig.duration_s={DURATION_S}", f"loop.rate_hz={RATE_HZ}", "loop.clock=virtual",
    "open_loop.until_s=0", "model.x0=[10.0, 5.0]",
    'reference.tank1={kind="constant", value=10.0}',
    'reference.tank2={kind="constant", value=5.0}',
    "driver.tanks=[{h0=10.0}, {h0=5.0}]", "driver.coupling.mode=off",
]


@dataclass(frozen=True)
class Case:
    name: str  # row label
    fault: str  # the [[driver.faults]] entry, TOML inline table without at_s
    cause: str  # expected trip code ("" = not a supervisor trip)
    max_ticks: int  # detection bound after onset [ticks]
    latched: bool = False  # stops under every policy
    driver_fault: str = ""  # a driver fault's code (driver_<code>): exit 3 under every policy
    why: str = ""  # how it is caught
    extra: tuple[str, ...] = ()  # more --set overrides for this case

    def faults(self) -> str:
        return f"driver.faults=[{{at_s={AT_S}, {self.fault}}}]"


S5 = "for_s=5.0"
CASES = [
    Case("sensor off", f'target="sensor1", kind="off", {S5}', "nan", 3, why="NaN, 3 in a row"),
    Case("sensor stuck (at 14 cm)", f'target="sensor1", kind="stuck", value=14.0, {S5}', "rate", 3,
         why="jump from 10 to 14 cm"),
    Case("sensor stuck (at onset, setpoint step)", 'target="sensor1", kind="stuck", for_s=10.0',
         "stuck", 700, why="unchanged 5 s while the pump moved 1 V",
         extra=('reference.tank1={kind="step", before=10.0, after=12.0, at_s=20.0}',)),
    Case("sensor garbage", f'target="sensor1", kind="garbage", {S5}', "range", 3,
         why="out of range / jump"),
    Case("sensor wrong (bias +4 cm)", f'target="sensor2", kind="wrong", bias=4.0, {S5}',
         "rate", 3, why="jump of 4 cm"),
    Case("sensor slow (2 Hz)", f'target="sensor1", kind="slow", rate_hz=2.0, {S5}', "stale", 25,
         why="sample older than 0.2 s"),
    Case("sensor delayed (0.5 s)", f'target="sensor2", kind="delayed", delay_s=0.5, {S5}',
         "", 1, driver_fault="contract",
         why="its sample time runs 0.5 s back: the driver boundary"),
    Case("sensor intermittent", f'target="sensor1", kind="intermittent", period_s=1.0, '
         f'duty=0.5, {S5}', "stale", 75, why="dropout longer than 0.2 s"),
    Case("pump off", 'target="pump1", kind="off"', "dry_run", 1500, latched=True,
         why="pump at >= 10 V for 10 s, level not rising"),
    Case("pump stuck (on, 12 V)", 'target="pump1", kind="stuck", value=12.0', "level_high",
         3000, why="level above 28 cm"),
    Case("pump garbage (6-12 V)", 'target="pump1", kind="garbage", low=6.0, high=12.0',
         "level_high", 3000,
         why="level above 28 cm"),
    Case("pump wrong (scale 0.2)", 'target="pump1", kind="wrong", scale=0.2', "dry_run", 1500,
         latched=True, why="full pump cannot lift the level"),
    Case("pump failure", 'target="pump2", kind="failure"', "dry_run", 1500, latched=True,
         why="pump at >= 10 V for 10 s, level not rising"),
    Case("tank leak (k 0.6)", 'target="tank1", kind="leak", leak_k=0.6', "dry_run", 1500,
         latched=True, why="pump near full cannot hold the level"),
    Case("link drop", 'target="link", kind="drop", for_s=1.0', "", 1,
         driver_fault="connection", why="DriverConnectionError"),
]
# not tripped, by design: the DO and the law absorb them (see docs/safety.md)
BENIGN = [
    Case("pump slow (1 Hz)", 'target="pump1", kind="slow", rate_hz=1.0', "", 0),
    Case("pump delayed (0.3 s)", 'target="pump1", kind="delayed", delay_s=0.3', "", 0),
    Case("pump intermittent", 'target="pump1", kind="intermittent", period_s=1.0, duty=0.5',
         "", 0),
]
POLICIES = ("stop", "hold")


def expected_exit(case: Case, policy: str) -> int:
    if case.driver_fault:
        return 3
    if not case.cause:
        return 0
    if policy == "stop" or case.latched:
        return 4
    # hold: a transient sensor fault is ridden out; a lasting pump fault ends still tripped
    return 0 if "for_s" in case.fault else 4


def mcap_view(path: Path) -> dict:
    """What the mcap library's own indexed reader sees: message counts and the event codes."""
    from mcap.reader import make_reader

    from rigd.sinks.encoding import decode_event

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {cid: ch.topic for cid, ch in summary.channels.items()}
        counts = {topics[c]: n for c, n in summary.statistics.channel_message_counts.items()}
        codes = [decode_event(m.data)[2] for _, _, m in reader.iter_messages(topics=["/rig/event"])]
    return {"mcap_samples": counts.get("/rig/sample", 0), "mcap_events": codes}


def run_case(case: Case, policy: str, log_path: Path) -> dict:
    """Run one cell and judge it from its MCAP log; returns the measured figures."""
    from rigd.config import load
    from rigd.run import execute
    from rigd.logs.parts import read_log

    from rigd.logs.recompute import summary_of
    from rigd.summary import summarise, to_json

    cfg = load(None, BASE + [*case.extra, case.faults(), f"safety.policy={policy}",
                             f'log.path="{log_path}"'])
    loop, res = execute(cfg, progress=False, handle_signals=False)
    log = read_log(log_path)
    same = ("ticks", "late_ticks", "skipped_ticks", "tanks", "stop_reason", "exit_code")
    live, rep = summarise(cfg, res), summary_of(log)
    s = log.samples
    indexed = mcap_view(log_path)
    onset_k = int(round(AT_S * RATE_HZ))
    trip = [e for e in log.events if e[2] == "state_tripped"]
    driver_ev = [e for e in log.events if e[2].startswith("driver_")]
    first = trip[0] if trip else (driver_ev[0] if driver_ev else None)
    det_k = int(round(first[0] * RATE_HZ)) if first else None
    u1, u2 = s["u1"], s["u2"]
    row = {
        "case": case.name, "policy": policy, "exit_code": res.exit_code,
        "ticks": res.ticks, "logged": len(s),
        "seq_contiguous": bool(len(s) and (s["seq"] == range(len(s))).all()),
        # faulty samples seen up to and including the one that tripped
        "detect_ticks": det_k - onset_k + 1 if det_k is not None else None,
        "cause": (first[3].split(":")[1].strip() if trip else first[2]) if first else "",
        "events": [e[2] for e in log.events],
        "commanded_end": list(loop.driver.commanded) if loop else None,
        "last_u_zero": bool(len(s) and u1[-1] == 0.0 and u2[-1] == 0.0),
        # replay rebuilds the live run's figures, stop reason and exit code from the log
        "replay_same": to_json({k: live[k] for k in same}) == to_json({k: rep[k] for k in same}),
        **indexed,
    }
    if trip:  # pumps at 0 V from the trip tick on (in the log, that tick included)
        k = det_k
        row["zero_at_trip"] = bool(len(s) > k and u1[k] == 0.0 and u2[k] == 0.0)
        row["logged_through_trip"] = bool(len(s) > k and abs(float(s["t"][k]) - first[0]) < 1e-9)
    return row


def main() -> None:
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as d:
        for case in CASES + BENIGN:
            for policy in POLICIES:
                r = run_case(case, policy, Path(d) / f"{len(rows)}.mcap")
                rows.append((case, r))
    print("| fault (t = 20 s) | caught by | trip code | detection [ticks at 100 Hz] (bound) "
          "| exit stop / hold |")
    print("|---|---|---|---|---|")
    for i in range(0, len(rows), 2):
        case, a = rows[i]
        b = rows[i + 1][1]
        det = "-" if a["detect_ticks"] is None else f"{a['detect_ticks']} ({case.max_ticks})"
        code = a["cause"] or "none"
        print(f"| {case.name} | {case.why or 'not needed: the law absorbs it'} | {code} | {det} "
              f"| {a['exit_code']} / {b['exit_code']} |")


if __name__ == "__main__":
    main()
