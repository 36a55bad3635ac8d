"""Shared test helpers."""

import os

import pytest

from rigd import build
from rigd.loop import Loop


@pytest.fixture(scope="session", autouse=True)
def _logs_to_tmp(tmp_path_factory):
    """Default run logs (runs/<stamp>-<controller>.mcap) go to a temp dir, not the checkout;
    subprocesses inherit it through the environment."""
    old = os.environ.get("RIGD_LOG_DIR")
    os.environ["RIGD_LOG_DIR"] = str(tmp_path_factory.mktemp("runs"))
    yield
    if old is None:
        os.environ.pop("RIGD_LOG_DIR", None)
    else:
        os.environ["RIGD_LOG_DIR"] = old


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
