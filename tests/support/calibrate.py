"""`rigd calibrate` played by a test as the operator: the process with pipes (its questions
read from stderr) and an operator who answers from the emulator's ruler and voltmeter."""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import threading
import time

from rigd.drivers.emulators.process import EmulatorProcess, rigd_args

FILL = "pump 6 4"  # the second mark: pump i at 6 V for 4 s, some 5 cm up


class Session:
    """`rigd calibrate` with pipes: questions ("? ...") read from its stderr."""

    def __init__(self, config: str, sets: list[str], *extra: str) -> None:
        self.proc = subprocess.Popen(rigd_args(["calibrate"], config, sets) + list(extra),
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, bufsize=1)
        self.err: list[str] = []
        self.out: list[str] = []
        self._questions: queue.Queue[str | None] = queue.Queue()
        self._threads = [threading.Thread(target=self._pump, daemon=True),
                         threading.Thread(target=lambda: self.out.extend(self.proc.stdout),
                                          daemon=True)]
        for t in self._threads:
            t.start()

    def _pump(self) -> None:
        for line in self.proc.stderr:
            self.err.append(line)
            if line.startswith("? "):
                self._questions.put(line[2:].strip())
        self._questions.put(None)

    def question(self, timeout: float = 60.0) -> str | None:
        return self._questions.get(timeout=timeout)

    def answer(self, text: str) -> None:
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def finish(self, timeout: float = 60.0, close: bool = True) -> tuple[int, str]:
        """Its exit code and stdout, stdin closed first (or left open: it ends by itself)."""
        if close:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(10)
            for t in self._threads:
                t.join(10)
        return self.proc.returncode, "".join(self.out)


def meter(emu: EmulatorProcess) -> tuple[list[float], list[float]]:
    """The emulator's ruler and voltmeter now (its SIGUSR1 line)."""
    before = sum("meter:" in ln for ln in emu.lines)
    os.kill(emu.proc.pid, signal.SIGUSR1)
    end = time.monotonic() + 30
    while sum("meter:" in ln for ln in emu.lines) <= before:
        assert time.monotonic() < end, emu.output
        time.sleep(0.02)
    line = [ln for ln in emu.lines if "meter:" in ln][before]
    lv, pv = re.search(r"levels \[([^]]*)\] cm, pumps \[([^]]*)\] V", line).groups()
    return [float(v) for v in lv.split(",")], [float(v) for v in pv.split(",")]


def operate(s: Session, emu: EmulatorProcess) -> None:
    """Answer every question as an operator with a ruler and a voltmeter would."""
    filled: set[int] = set()
    while (q := s.question()) is not None:
        if m := re.match(r"tank (\d), level (\d) of 2", q):
            i, k = int(m.group(1)) - 1, int(m.group(2))
            if k == 2 and i not in filled:
                filled.add(i)
                s.answer(FILL)
                continue
            s.answer(f"{meter(emu)[0][i]:.5f}")
        elif m := re.match(r"pump (\d) at", q):
            s.answer(f"{meter(emu)[1][int(m.group(1)) - 1]:.5f}")
        elif q.startswith("the pumps run next"):
            s.answer("y")
        else:
            raise AssertionError(q)
