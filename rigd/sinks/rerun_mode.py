"""The Rerun viewer modes, parsed without importing rerun (config validation stays light)."""

from __future__ import annotations

from typing import NamedTuple

MODES = "off | save:PATH.rrd | spawn | connect[:URL] | serve[:PORT]"
DEFAULT_PORT = 9876


class Mode(NamedTuple):
    kind: str  # off | save | spawn | connect | serve
    arg: str = ""  # save: path; connect: URL; serve: port


def local_url(port: int | str = DEFAULT_PORT) -> str:
    """The URL of a viewer on this machine's loopback at `port`."""
    return f"rerun+http://127.0.0.1:{port}/proxy"


def parse(text: str) -> Mode:
    """'save:run.rrd' -> Mode('save', 'run.rrd'); raise ValueError naming the choices."""
    kind, sep, arg = text.strip().partition(":")
    if kind in ("off", "spawn") and not sep:
        return Mode(kind)
    if kind == "save" and arg:
        return Mode(kind, arg)
    if kind == "connect":
        url = local_url(arg) if arg.isdigit() else arg or local_url()
        if not url.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise ValueError(f"connect URL must start with rerun+http:// (or rerun://, "
                             f"rerun+https://), got {arg!r}")
        return Mode(kind, url)
    if kind == "serve":
        port = arg or str(DEFAULT_PORT)
        if not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"serve port must be 1-65535, got {arg!r}")
        return Mode(kind, port)
    raise ValueError(f"expected {MODES}, got {text!r}")
