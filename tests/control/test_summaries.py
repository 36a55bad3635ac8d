"""Every law's run summary stays the same bits as the reference revision's: the default job
(to 190 s, past the valve opening) and the same with 0.05 cm sensor noise and 0.2 s pump lag,
per law, and Table 3's ASMC, compiled and pure, against tests/data/summaries.json (written from
34a70f5 by tests/support/summaries.py, which says how)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from support import summaries

ROOT = summaries.DATA.parents[2]


def _run(pure: bool) -> dict:
    env = {**os.environ, "RIGD_PURE": "1" if pure else "0"}
    p = subprocess.run([sys.executable, "-m", "tests.support.summaries"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "older than" not in p.stderr and "size changed" not in p.stderr, p.stderr
    return json.loads(p.stdout)


@pytest.mark.parametrize("pure", [False, True], ids=["compiled", "pure"])
def test_every_laws_summary_is_the_reference_bits(pure, compiled_tick):
    stored = json.loads(summaries.DATA.read_text())
    got = _run(pure)
    status = got["status"]
    assert (status["compiled"] == 0 and status["source"] > 0) if pure else \
        (status["source"] == 0 and status["compiled"] > 0), status
    assert sorted(got["cases"]) == sorted(stored)  # every law, both variants, Table 3's ASMC
    differ = [name for name in stored if got["cases"][name] != stored[name]]
    assert differ == [], {name: (got["cases"][name], stored[name]) for name in differ}
