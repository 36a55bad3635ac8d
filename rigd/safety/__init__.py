"""The safety supervisor, one module per job: the state machine (supervisor.py), the sensor
checks (sensors.py), the command filter with the dry-run guard and the gain bound
(command.py), and the loop's watchdog (watchdog.py)."""

from .supervisor import FATAL, RUNNING, STARTING, STOPPED, TRIPPED, Supervisor, supervisor

__all__ = ["FATAL", "RUNNING", "STARTING", "STOPPED", "TRIPPED", "Supervisor", "supervisor"]
