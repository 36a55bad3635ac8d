"""The study file (`rigd study --config S.toml`, `rigd tune`): a base config, a grid of axes and
random variations, and (for `rigd tune`) the cost and search space. Validated like a config:
unknown keys and wrong types are errors that name the study file and the key.

    [study]   base = "../sim.toml", set = [...], compare = "controller.kind", metrics = [...]
    [[grid]]  key = "controller.kind", values = [...]        one key, one level per value
    [[grid]]  name = "gains", levels.fast = ["controller.asmc.C=0.2", ...]   named sets
    [random]  samples = 200, seed = 2019, seed_key = "driver.seed"
    [[random.vary]]  key = "driver.tanks[0].k_odd", dist = "uniform", low = 0.8, high = 1.2,
                     relative = true
    [tune]    (rigd/study/tune.py)
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, model_validator

from rigd.control.params import Params

METRICS = ("ss_erms", "u_norm2", "u_max", "u_tv", "u_tv_rate", "u_energy")  # TankStats.result


class StudySection(Params):
    base: str = Field(description="the base config, relative to the study file")
    set: list[str] = Field(default_factory=list, description="--set overrides of every run")
    compare: str | None = Field(None, description="the axis whose levels the report ranks "
                                "(default: the controller.kind axis, else the first)")
    metrics: list[Literal[METRICS]] = Field(  # type: ignore[valid-type]
        default_factory=lambda: ["ss_erms", "u_norm2", "u_max", "u_tv"],
        description="per-tank summary figures the report shows (lower is better)")
    logs: bool = Field(False, description="an MCAP log per run in <out>/logs/")


class Axis(Params):
    """One grid axis: `key` with `values` (a level per value), or `name` with `levels`, named
    lists of --set overrides (gain sets: several keys at once)."""

    key: str | None = None
    values: list[Any] | None = Field(None, min_length=1)
    name: str | None = None
    levels: dict[str, list[str]] | None = Field(None, min_length=1)

    @model_validator(mode="after")
    def _one_form(self) -> "Axis":
        if (self.key is None) == (self.name is None) or (self.key is None) != (
                self.values is None) or (self.name is None) != (self.levels is None):
            raise ValueError("an axis is either key + values or name + levels")
        return self

    @property
    def label(self) -> str:
        return self.key if self.key is not None else self.name  # type: ignore[return-value]

    def level_sets(self) -> list[tuple[str, list[str]]]:
        """(level label, its --set overrides), in file order."""
        if self.levels is not None:
            return list(self.levels.items())
        return [(_label(v), [f"{self.key}={toml_value(v)}"]) for v in self.values or []]


class Vary(Params):
    """A random variation: one draw per sample from `dist`, put at `key` (or at every key of
    `keys`, the same draw); relative = true multiplies each key's base value by the draw."""

    key: str | None = None
    keys: list[str] | None = Field(None, min_length=1)
    dist: Literal["uniform", "normal", "loguniform", "integers", "choice"]
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = Field(None, ge=0.0)
    values: list[Any] | None = Field(None, min_length=1)
    relative: bool = False

    @model_validator(mode="after")
    def _complete(self) -> "Vary":
        if (self.key is None) == (self.keys is None):
            raise ValueError("a variation names key or keys, not both")
        need = {"uniform": ("low", "high"), "loguniform": ("low", "high"),
                "integers": ("low", "high"), "normal": ("mean", "std"),
                "choice": ("values",)}[self.dist]
        missing = [n for n in need if getattr(self, n) is None]
        if missing:
            raise ValueError(f"dist = {self.dist!r} needs {', '.join(missing)}")
        if self.dist in ("uniform", "loguniform", "integers") and not self.low <= self.high:
            raise ValueError(f"low ({self.low}) must not exceed high ({self.high})")
        if self.dist == "loguniform" and not self.low > 0.0:
            raise ValueError("loguniform needs low > 0")
        return self

    @property
    def targets(self) -> list[str]:
        return [self.key] if self.key is not None else list(self.keys or [])

    def draw(self, rng: Any) -> Any:
        """One value from rng (a numpy Generator), as a plain Python number or value."""
        d = self.dist
        if d == "uniform":
            return float(rng.uniform(self.low, self.high))
        if d == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        if d == "normal":
            return float(rng.normal(self.mean, self.std))
        if d == "integers":
            return int(rng.integers(int(self.low), int(self.high), endpoint=True))
        return self.values[int(rng.integers(len(self.values)))]  # type: ignore[index]


class RandomSpec(Params):
    samples: int = Field(0, ge=0, description="random plants per grid cell; 0: no variations")
    seed: int = Field(0, ge=0)
    seed_key: str = Field("driver.seed", description="gets a fresh seed per sample ('' none)")
    vary: list[Vary] = Field(default_factory=list)


class StudyFile(Params):
    study: StudySection
    grid: list[Axis] = Field(default_factory=list)
    random: RandomSpec = RandomSpec()
    tune: dict[str, Any] | None = Field(None, description="rigd tune's section (tune.py)")

    @model_validator(mode="after")
    def _unique_axes(self) -> "StudyFile":
        labels = [a.label for a in self.grid]
        dup = {x for x in labels if labels.count(x) > 1}
        if dup:
            raise ValueError(f"grid: axis {sorted(dup)[0]!r} appears twice")
        if self.study.compare is not None and self.study.compare not in labels:
            raise ValueError(f"study.compare: {self.study.compare!r} is not a grid axis "
                             f"({', '.join(labels) or 'no axes'})")
        return self


def _label(v: Any) -> str:
    return v if isinstance(v, str) else toml_value(v)


def toml_value(v: Any) -> str:
    """v as one inline TOML value that parses back to exactly v (floats by repr)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return repr(v)
    if isinstance(v, str):
        import json

        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{toml_value(str(k))} = {toml_value(x)}"
                                for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {v!r}")
