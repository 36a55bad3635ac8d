"""Shared test helpers."""

import os
import shutil
import sys
import tempfile

import pytest

from rigd import build
from rigd.loop import Loop


# Default run logs (runs/<stamp>-<controller>.mcap) go to a temp dir, not the checkout. Set at
# import, before test modules copy os.environ for their subprocesses.
_RUNS = tempfile.mkdtemp(prefix="rigd-test-runs-")
os.environ["RIGD_LOG_DIR"] = _RUNS


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_RUNS, ignore_errors=True)


def pytest_terminal_summary(terminalreporter):
    """The config fuzz's figure (tests/test_config_fuzz.py), when it ran."""
    fuzz = sys.modules.get("test_config_fuzz")
    if fuzz is not None and fuzz.TALLY["cases"]:
        terminalreporter.write_line(fuzz.report())


@pytest.fixture
def make_loop():
    """Build the daemon's Loop for a config, on the config's own driver (opened) unless given."""

    def make(cfg, driver=None, sinks=()):
        if driver is None:
            driver = build.driver(cfg)
            driver.open()
        return Loop(driver, build.law(cfg), build.references(cfg), build.clock(cfg),
                    cfg.rig.duration_s, 1.0 / cfg.loop.rate_hz, build.tank_stats(cfg), sinks)

    return make


@pytest.fixture
def no_driver(monkeypatch):
    """Fail the test if anything builds a driver (bad input must touch no hardware)."""
    def refuse(cfg):
        raise AssertionError("a driver was built for input that should have been refused")
    monkeypatch.setattr(build, "driver", refuse)


@pytest.fixture(scope="session")
def firmware_build():
    """The compiled firmware and its simavr harness (tools/build_firmware.sh, run by set-up).
    Without them the test skips and says why, unless RIGD_REQUIRE_FIRMWARE=1 (CI sets it):
    then it fails, so a missing toolchain cannot pass as a skip."""
    from rigd.drivers.emulators.avr import missing

    why = missing()
    if why is not None:
        if os.environ.get("RIGD_REQUIRE_FIRMWARE") == "1":
            pytest.fail(f"RIGD_REQUIRE_FIRMWARE=1 but {why}")
        pytest.skip(why)
