"""Exit codes of rigd, one per kind of ending, so scripts can tell faults apart."""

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


class SafetyTrip(Exception):
    """The supervisor stopped the run; pumps are already at 0 V."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


class ConfigError(Exception):
    """A config that cannot run; the message is ready for the user (no traceback)."""
