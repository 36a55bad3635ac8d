"""Fakes the timing tests share: a time source that moves only when told to."""


class FakeTime:
    """Monotonic ns that moves only when sleep() is called or a test advances `now`."""

    def __init__(self, start: int = 1_000_000_000):
        self.now = start
        self.sleeps: list[float] = []

    def time_ns(self) -> int:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += int(round(s * 1e9))
