"""mcap.writer for the writer process, imported without importlib.metadata.

mcap.writer asks importlib.metadata for its own version at import (for its default library
name, which rigd's writer overrides with "rigd"): importing importlib.metadata loads the email
parser, zipfile and csv and scans site-packages, about a fifth of the writer process's start-up
CPU, for a string the mcap package holds itself (mcap.__version__, the version its
distribution is built with). While mcap.writer is imported by a process of one thread (the
writer process starting), a stand-in answers that one call from mcap.__version__; any other
name asked meanwhile goes to the real module.
"""

from __future__ import annotations

import sys
import types
from typing import Any


def writer_module() -> Any:
    """The mcap.writer module (imported once). The stand-in goes in only while this is the
    process's one thread: no other thread can find it in sys.modules meanwhile."""
    import threading

    if ("mcap.writer" in sys.modules or "importlib.metadata" in sys.modules
            or threading.active_count() > 1):
        import mcap.writer

        return mcap.writer
    import lz4.frame  # noqa: F401 - mcap.writer's own imports, before the stand-in goes in,
    import mcap  # so only mcap.writer ever sees it
    import mcap._chunk_builder  # noqa: F401
    import mcap.exceptions  # noqa: F401
    import mcap.records  # noqa: F401
    import zstandard  # noqa: F401

    stand_in = types.ModuleType("importlib.metadata")

    class PackageNotFoundError(ModuleNotFoundError):
        pass

    def version(name: str) -> str:
        if name == "mcap":
            return mcap.__version__
        sys.modules.pop("importlib.metadata", None)
        import importlib.metadata

        return importlib.metadata.version(name)

    stand_in.PackageNotFoundError, stand_in.version = PackageNotFoundError, version
    sys.modules["importlib.metadata"] = stand_in
    try:
        import mcap.writer
    finally:
        if sys.modules.get("importlib.metadata") is stand_in:
            del sys.modules["importlib.metadata"]
    return mcap.writer
