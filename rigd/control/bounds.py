"""The caps on rigd's config values, in one place so that every model and the docs
(docs/configuration.md) say the same. Each lies far beyond any sane setting of the 33-230 rig or
of a study of it, and below where a value would stall the loop, exhaust memory or overflow a
computation (a run of 1e308 s, a ramp that never ends, 1e300 RK4 sub-steps a tick)."""

YEAR_S = 366 * 86_400.0
"""Any run length or rig time [s]: a year. Longer is a typo; a run that should not end at all
will get a spelling of its own, not a huge number."""

LEVEL_CM = 1_000.0
"""Any level, level offset or level-like signal value [cm]: 10 m, taller than any tank rig (the
33-230's tanks are 30 cm)."""

VOLTS = 1_000.0
"""Any voltage [V]: config/paper-table3.toml's "unsaturated" pumps; no pump amplifier gives
more (the 33-230's give 12 V)."""

GAIN = 1e6
"""Any control-law gain or bound (Table 2's are 0.05-30.5, the adaptive bounds 1000)."""

GAIN_MIN = 1e-6
"""Any positive control-law gain, time or filter constant at least this: the laws divide by
them (C g, ti, tt, n_filter), and with every value in [GAIN_MIN, GAIN] and the model's pump
gains at least PUMP_K_MIN a law's output stays finite over every input the loop can give it."""

MODEL_K = 10.0
"""|k1..k4| of the model (74) and of the sim's tanks: 50 times the 33-230's ~0.2."""

PUMP_K_MIN = 1e-3
"""The model's pump gains k2, k4 at least this [cm/s per V], 1/200 of the 33-230's: the laws
divide by them (the equivalent control -(F + dhat_dot - yr_dot) / g)."""

RATE_HZ = 20_000.0
"""The loop's top rate: a tick takes microseconds, the tanks' time constants tens of seconds."""

MIN_RATE_HZ = 1.0
"""The loop's lowest rate: below 1 Hz the tanks are under-sampled and a tick outlasts the
timeouts and watchdogs (all at most a second by default)."""

WAIT_S = 60.0
"""Any timeout, watchdog or ramp [s]: a minute. A link that is silent that long is dead, and a
stopping rig must reach 0 V well before systemd's 90 s stop timeout ends in SIGKILL."""

REQUEST_S = 1.0
"""One request to a device (serial, Modbus) [s]: longer stalls a loop that runs at 1 Hz or more."""

RETRIES = 10
"""Re-sends of one request: each costs up to a request timeout, inside one tick."""

CHANNELS = 2
"""Per-tank lists (levels, pumps, tanks, x0, u): the rig has two tanks, rigd maps tank i to
entry i."""

ITEMS = 1_000
"""Other lists (faults, reference segments): a thousand is already a table, not a config."""

TEXT = 4_096
"""Any string (a path, a host, an interface name): PATH_MAX."""
