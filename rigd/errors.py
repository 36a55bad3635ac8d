"""Exit codes of rigd, one per kind of ending, so scripts can tell faults apart."""

EXIT_OK = 0  # completed, or stopped cleanly by SIGINT/SIGTERM
EXIT_ERROR = 1  # anything else
EXIT_USAGE = 2  # usage or config error (no hardware touched)
EXIT_DRIVER = 3  # driver or link fault
EXIT_SAFETY = 4  # safety trip


class SafetyTrip(Exception):
    """The supervisor stopped the run; pumps are already at 0 V."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
