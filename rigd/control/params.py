"""The one strict base of rigd's config models: the laws' gains here, the drivers' sections,
rigd's own. A key nobody knows, or nan/inf anywhere, is a config error naming the field."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
