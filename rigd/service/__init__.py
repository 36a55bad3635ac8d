"""rigd as a service (docs/service.md): the systemd notify protocol, the state file kept across
restarts, and the housekeeping the loop hands its spare moments to."""
