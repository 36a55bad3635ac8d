"""Config of a third-party driver: any `[driver] kind` that is not built in is looked up in the
entry-point group `rigd.drivers`, and its keys are validated by the driver class's own
`config_model` (a pydantic model) when it declares one, before any hardware is touched. A
log's stored config (validation context STORED) keeps a driver that is not installed here as
stored: it was validated when the run ran, and reading the log needs no driver."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, PrivateAttr, ValidationInfo, model_validator

STORED = "stored"  # validation context key: the config comes from a log (rigd.config.from_log)


class PluginDriverConfig(BaseModel):
    model_config = ConfigDict(extra="allow")

    kind: str
    _settings: Any = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _resolve(self, info: ValidationInfo) -> "PluginDriverConfig":
        from . import DriverError, driver_class

        try:
            cls = driver_class(self.kind)
        except DriverError as exc:
            if (info.context or {}).get(STORED):
                self._settings = self
                return self
            raise ValueError(str(exc)) from None
        model = getattr(cls, "config_model", None)
        data = {"kind": self.kind, **(self.model_extra or {})}
        self._settings = model.model_validate(data) if model is not None else self
        return self

    def settings(self) -> Any:
        """What the driver's constructor gets: its own validated model, or this config."""
        return self._settings
