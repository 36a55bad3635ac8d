"""What a process loads at start-up: what it does not need stays unloaded, and what is imported
around a library's own start-up behaves as the library does. Each case is a fresh interpreter
(sys.modules of a test process holds everything other tests imported)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest


def _python(code: str) -> str:
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def test_the_config_schema_loads_no_supervisor_and_build_still_gets_its_function():
    out = _python("""
        import sys
        import rigd.config.loader
        print("supervisor" if "rigd.safety.supervisor" in sys.modules else "none")
        import rigd.runtime.loop  # imports rigd.safety.supervisor, the module, first
        from rigd import build
        from rigd.config import loads
        from rigd.safety import Supervisor
        cfg = loads("")
        print(type(build.supervisor(cfg, build.law(cfg))) is Supervisor)
    """).split()
    assert out == ["none", "True"]


def test_the_writer_process_imports_mcap_writer_without_importlib_metadata_and_same_version():
    out = _python("""
        import sys
        from rigd.sinks.mcap_lib import writer_module
        w = writer_module()
        print("metadata" if "importlib.metadata" in sys.modules else "none")
        import importlib.metadata
        print(w.LIBRARY_IDENTIFIER == "mcap-python/" + importlib.metadata.version("mcap"))
        print(importlib.metadata.version("pydantic") != "")  # the real module, not the stand-in
    """).split()
    assert out == ["none", "True", "True"]


def test_the_modbus_emulator_imports_its_servers_without_aiohttp_and_aiohttp_loads_after():
    pytest.importorskip("pymodbus")
    out = _python("""
        import sys
        from rigd.drivers.emulators.modbus_io import _servers
        serial, tcp = _servers()
        print(tcp.__name__, "aiohttp" if "aiohttp" in sys.modules else "none")
        try:
            import aiohttp.web
        except ImportError:  # the web extra not installed: nothing left to show
            print("absent")
        else:
            print(aiohttp.web.__name__)
    """).split()
    assert out[:2] == ["ModbusTcpServer", "none"]
    assert out[2] in ("aiohttp.web", "absent")


def test_rigd_ctl_loads_no_toml_parser_and_no_secrets():
    out = _python("""
        import sys
        from rigd.cli import main
        code = main(["ctl", "status", "--socket", "/nonexistent/rigd.sock"])
        print(code, sorted({"tomllib", "secrets"} & set(sys.modules)))
    """)
    assert out.split()[0] == "3"
    assert out.strip().endswith("[]")
