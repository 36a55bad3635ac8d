"""Exit codes of rigd, one per kind of ending, so scripts can tell faults apart, and the roots
of rigd's exceptions: every error rigd raises is a RigdError that carries its exit code; the
three interrupts a signal or the watchdog raise into the control thread are RigdInterrupts."""

EXIT_OK = 0  # completed, or stopped cleanly by SIGINT/SIGTERM
EXIT_ERROR = 1  # anything else
EXIT_USAGE = 2  # usage or config error (no hardware touched)
EXIT_DRIVER = 3  # driver or link fault
EXIT_SAFETY = 4  # safety trip
EXIT_INTERRUPTED = 130  # a study or tune stopped by SIGINT/SIGTERM before its end (128 + SIGINT)


# a fault that ends the loop: its event code prefix -> (stop-reason wording, exit code); the
# event is `{kind}_{code}` (internal: the exception's type), so replay rebuilds the ending
FAULTS = {"driver": ("driver fault", EXIT_DRIVER), "safety": ("safety trip", EXIT_SAFETY),
          "internal": ("internal error", EXIT_ERROR)}
# the clean endings' event codes (exit 0): the run's last event of these or a FAULTS kind is
# its ending
CLEAN = ("completed", "stopped")


def fault_ending(kind: str, code: str, message: str) -> tuple[str, int]:
    """stop_reason and exit code of a run the loop ended on fault `kind` ("driver" |
    "safety" | "internal"); its event is `{kind}_{code}` with `message`, so replay rebuilds
    the same."""
    wording, exit_code = FAULTS[kind]
    return f"{wording} ({code}): {message}", exit_code


class RigdError(Exception):
    """The root of rigd's own errors. `exit_code` is what a command ends with when nothing
    nearer handles the error (rigd.cli says it in one line): the kinds' codes are set here and
    beside each kind, so the map stays in one place to read."""

    exit_code = EXIT_ERROR


class RigdInterrupt(BaseException):
    """The root of rigd's asynchronous interrupts (a stop signal in start-up or in a blocked
    tick, the watchdog's on a hung link): raised into the control thread from a signal handler
    or another thread, they must get past a driver's `except Exception` around its I/O, as
    KeyboardInterrupt does. Nothing else in rigd is a BaseException."""


class SafetyTrip(RigdError):
    """The supervisor stopped the run; pumps are already at 0 V."""

    exit_code = EXIT_SAFETY

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


class ConfigError(RigdError):
    """A config that cannot run; the message is ready for the user (no traceback)."""

    exit_code = EXIT_USAGE
