"""The operator page: an aiohttp app, a client of the daemon's control socket (docs/operation.md)."""
