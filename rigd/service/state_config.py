"""The [state] config section: the state file that carries a run's learnt state across restarts
(kept here, beside its code; docs/service.md)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigd.control.params import Params, Text


class StateConfig(Params):
    """CLI: --resume."""

    path: Text = Field("", description="state file; empty = <log.dir>/rigd-state.json")
    every_s: float = Field(0.0, ge=0.0, le=86_400.0, description="write the state file every "
                           "this many wall seconds while the loop is closed, and at the stop; "
                           "0 = never")
    resume: bool = Field(False, description="start from the state file: closed loop at once, "
                         "the learnt adaptive state, the references where they were")
    on_invalid: Literal["refuse", "fresh"] = Field(
        "refuse", description="resume, but the state file is missing, corrupt, out of bounds "
        "or from another config: refuse to start (exit 2), or start fresh (a warning event)")

    def file(self, log_dir: str) -> str:
        import os

        return self.path or os.path.join(log_dir, "rigd-state.json")
