"""Fakes the tests share: a time source that moves only when told to, sinks that keep what
they are given, drivers that pass through to a real one but for what a test fakes, and an
installed-style plugin distribution for the entry-point tests."""


class FakeTime:
    """Monotonic ns that moves only when sleep() is called, a test advances `now`, or (with
    poll_ns) each reading costs poll_ns of fake time, as a busy-wait's polls do."""

    def __init__(self, start: int = 1_000_000_000, poll_ns: int = 0):
        self.now, self.poll_ns = start, poll_ns
        self.polls = 0  # time_ns() calls
        self.sleeps: list[float] = []

    def time_ns(self) -> int:
        self.polls += 1
        self.now += self.poll_ns
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += int(round(s * 1e9))


class Keep:
    """A sink that keeps every record it is given."""

    def __init__(self):
        self.records = []

    def submit(self, rec):
        self.records.append(rec)

    def event(self, *a):
        pass


class StopAfter(Keep):
    """A sink that asks the loop to stop after n records, as a signal handler would."""

    def __init__(self, n):
        super().__init__()
        self.n, self.loop = n, None

    def submit(self, rec):
        super().submit(rec)
        if len(self.records) == self.n:
            self.loop.request_stop("SIGTERM")


class Wrapped:
    """A driver passing everything through to `inner`; a subclass overrides what it fakes."""

    def __init__(self, inner):
        self.inner = inner

    def __getattr__(self, name):
        return getattr(self.inner, name)


class StallingDriver(Wrapped):
    """`inner`, whose read stalls the fake time `ft` by stall_ms: at read number `at`, or at
    every `every`-th read."""

    def __init__(self, inner, ft, stall_ms, at=None, every=None):
        super().__init__(inner)
        self.ft, self.stall_ns, self.at, self.every, self.k = ft, stall_ms * 1_000_000, at, every, 0

    def read(self, t):
        self.k += 1
        if self.k == self.at or (self.every and self.k % self.every == 0):
            self.ft.now += self.stall_ns
        return self.inner.read(t)


def plugin_dist(where, module: str, target: str, source: str, group: str = "rigd.drivers") -> None:
    """An installed-style distribution of `module` in the folder `where`: the module, and a
    dist-info whose entry point in `group` names `module:target` as the kind <module without
    "rigd_">. On a child process's sys.path it is found like an installed plugin."""
    import textwrap

    (where / f"{module}.py").write_text(textwrap.dedent(source))
    dist = where / f"{module}-0.1.dist-info"
    dist.mkdir()
    name = module.replace("_", "-")
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    kind = module.removeprefix("rigd_")
    (dist / "entry_points.txt").write_text(f"[{group}]\n{kind} = {module}:{target}\n")


def echo_driver(where) -> None:
    """The third-party driver kind "echo_daq" installed-style in `where` (plugin_dist): every
    tank reads its config's level_cm, every write is taken; its keys checked by its own model."""
    plugin_dist(where, "rigd_echo_daq", "EchoDaq", """
        from typing import Literal
        from pydantic import BaseModel, ConfigDict
        from rigd.drivers.base import Driver, Reading
        class EchoConfig(BaseModel):
            model_config = ConfigDict(extra="forbid")
            kind: Literal["echo_daq"]
            level_cm: float
        class EchoDaq(Driver):
            kind = "echo_daq"
            config_model = EchoConfig
            def __init__(self, config, n_tanks): self.level, self.n = config.level_cm, n_tanks
            def read(self, t): return Reading(t, [self.level] * self.n)
            def write(self, t, u): pass
            def safe_state(self): pass
    """)


# A [[commands]] schedule for a short run: a mark at 20 s, tank 1's reference to 16 cm at 40 s
SCHEDULE = """
[[commands]]
at_s = 20.0
method = "mark"
params = { note = "before the step" }
[[commands]]
at_s = 40.0
method = "set_reference"
params = { tank = 1, signal = 16.0 }
"""


def echo_log(where):
    """A 5 s log written by a real daemon with the echo driver installed in where/plugin (the
    plugin only on that process's path: a reader in another process does not have it)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    where = Path(where)
    (where / "plugin").mkdir()
    echo_driver(where / "plugin")
    (where / "echo.toml").write_text('[driver]\nkind = "echo_daq"\nlevel_cm = 4.0\n')
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": f"{where / 'plugin'}:{root}"}
    p = subprocess.run([sys.executable, "-m", "rigd", "--config", str(where / "echo.toml"),
                        "--duration", "5", "--log", str(where / "echo.mcap")], env=env,
                       cwd=where, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    return where / "echo.mcap"
