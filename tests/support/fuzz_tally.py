"""The config fuzz's tally (tests/config/test_config_fuzz.py counts into it): each xdist worker
hands its counts to the controller, which prints the sum after the run (tests/conftest.py)."""

from __future__ import annotations

from collections import Counter

TALLY: Counter = Counter()


def report(t: Counter = TALLY) -> str:
    return (f"config fuzz: {t['cases']} cases ({t['cases'] - t['processes']} in-process, "
            f"{t['processes']} rigd processes of which {t['runs']} ran the loop; in-process "
            f"{t['valid']} valid, {t['refused']} refused), "
            f"{t['tracebacks']} tracebacks, {t['hangs']} hangs")
