"""Shared test helpers."""

import pytest

from rigd import build
from rigd.loop import Loop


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
