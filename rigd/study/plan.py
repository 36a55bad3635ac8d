"""A study file expanded into its rows: every grid cell for every random sample, each row a
list of `--set` overrides of the base config, so that `rigd run --config BASE --set ...`
reruns any row on its own. Samples are shared across cells (common random numbers): plant j
is the same plant, noise realisation included, for every controller, so rows can be ranked
plant by plant. Sample j's draws come from a generator seeded by (seed, j) alone, so adding
samples keeps the first ones.
"""

from __future__ import annotations

import itertools
import math
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from pydantic import ValidationError

from .. import files
from ..config import Config, ConfigError, key_path, loads, resolved
from ..config.loader import flatten
from ..config.messages import format_validation
from .spec import StudyFile, toml_value
from ..errors import EXIT_USAGE, RigdError


MAX_RUNS = 100_000  # rows in one study: its plan, store and table are held in memory
SAY_ROWS = 1_000  # a study of more rows says so before checking them (about 5 ms a row)


class StudyError(RigdError):
    """A study that cannot run; the message names the file (and the row) and what is wrong."""

    exit_code = EXIT_USAGE


@dataclass(frozen=True)
class Row:
    id: int
    cell: dict[str, str]  # axis label -> level label
    sample: int | None  # None: the study has no random variations
    params: dict[str, Any]  # each varied key -> its value in this row (seed key included)
    sets: tuple[str, ...]  # the study's, the cell's, the sample's: in that order


@dataclass
class Study:
    path: Path
    spec: StudyFile
    base_path: Path
    base_text: str
    base: Config  # the base config with the study's own overrides
    rows: list[Row] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.path.stem

    @property
    def compare(self) -> str | None:
        """The axis the report ranks: study.compare, the controller.kind axis, the first."""
        labels = [a.label for a in self.spec.grid]
        if self.spec.study.compare:
            return self.spec.study.compare
        return "controller.kind" if "controller.kind" in labels else (labels or [None])[0]

    def command(self, row: Row) -> str:
        """The one command that reruns `row` on its own (from the current directory)."""
        return " ".join(["rigd", "--config", shlex.quote(_shown(self.base_path)),
                         *(f"--set {shlex.quote(s)}" for s in row.sets)])

    def config(self, row: Row, extra: tuple[str, ...] = ()) -> Config:
        """The row's config, validated; ConfigError names the study row."""
        try:
            return loads(self.base_text, [*row.sets, *extra], str(self.base_path))
        except ConfigError as exc:
            raise ConfigError(f"{self.path}: row {row.id} ({describe(row)}):\n{exc}") from None


def describe(row: Row) -> str:
    parts = [f"{k}={v}" for k, v in row.cell.items()]
    if row.sample is not None:
        parts.append(f"sample {row.sample}")
    return ", ".join(parts) or "the base"


def _shown(p: Path) -> str:
    try:
        return str(p.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(p.resolve())


def load(path: str | Path, check_rows: bool = True,
         say: Callable[[str], None] | None = None) -> Study:
    """Read and expand a study file. check_rows: validate every row's config now, so a sampled
    value out of its bounds stops the study before any run (naming the row); say: told so
    first when that takes a while."""
    path = Path(path)
    try:
        raw = files.load_toml(path, "study file")
    except files.FileError as exc:
        raise StudyError(str(exc)) from None
    try:
        spec = StudyFile.model_validate(raw)
    except ValidationError as exc:
        raise StudyError(format_validation(exc, str(path), raw)) from None
    base_path = (path.parent / spec.study.base)
    try:  # regular UTF-8 files of at most 1 MiB (not a FIFO, /dev/zero, a NUL), composed
        text = flatten(base_path)  # with those they extend: workers may not share the files
    except ConfigError as exc:
        raise StudyError(f"{files.shown(path)}: study.base: {exc}") from None
    try:
        base = loads(text, spec.study.set, str(base_path))
    except ConfigError as exc:
        raise StudyError(f"{path}: study.base + study.set:\n{exc}") from None
    study = Study(path, spec, base_path, text, base)
    study.rows = _rows(study)
    if check_rows:
        if say is not None and len(study.rows) > SAY_ROWS:
            say(f"{path}: checking the configs of its {len(study.rows)} runs")
        bad = []
        for row in study.rows:
            try:
                study.config(row)
            except ConfigError as exc:
                bad.append(str(exc))
        if bad:
            more = f"\n... and {len(bad) - 3} more rows" if len(bad) > 3 else ""
            raise StudyError("\n".join(bad[:3]) + more)
    return study


def _base_value(study: Study, key: str) -> Any:
    """key's value in the base config (a relative variation scales it)."""
    path = key_path(key)
    node: Any = resolved(study.base)
    for p in path or ():
        ok = (isinstance(p, int) and isinstance(node, list) and p < len(node)) or (
            isinstance(p, str) and isinstance(node, dict) and p in node)
        if not ok:
            raise StudyError(f"{study.path}: random.vary: {key!r} is not a key of the base "
                             f"config ({study.base_path})")
        node = node[p]
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise StudyError(f"{study.path}: random.vary: {key!r} is {node!r} in the base config, "
                         f"not a number to scale (relative = true)")
    return node


def _check_size(study: Study, cells: int, samples: int) -> None:
    """Refuse, before expanding it, a study of more than MAX_RUNS rows."""
    runs = cells * max(1, samples)
    if runs > MAX_RUNS:
        raise StudyError(f"{study.path}: {cells} grid cells x {max(1, samples)} random plants "
                         f"= {runs} runs, more than {MAX_RUNS} in one study (random.samples "
                         f"and the [[grid]] axes)")


def _rows(study: Study) -> list[Row]:
    import numpy as np

    spec = study.spec
    axes = [(a.label, a.level_sets()) for a in spec.grid]
    rnd = spec.random
    _check_size(study, math.prod(len(levels) for _, levels in axes), rnd.samples)
    cells = list(itertools.product(*(levels for _, levels in axes)))
    bases = {k: _base_value(study, k) for v in rnd.vary if v.relative for k in v.targets}
    samples: list[int | None] = list(range(rnd.samples)) if rnd.samples else [None]
    rows: list[Row] = []
    for j in samples:
        params: dict[str, Any] = {}
        if j is not None:
            rng = np.random.default_rng([rnd.seed, j])
            if rnd.seed_key:
                params[rnd.seed_key] = int(rng.integers(2**31 - 1))
            for v in rnd.vary:
                x = v.draw(rng)
                for k in v.targets:
                    params[k] = bases[k] * x if v.relative else x
        drawn = tuple(f"{k}={toml_value(x)}" for k, x in params.items())
        for cell in cells:
            label = {name: lv for (name, _), (lv, _) in zip(axes, cell)}
            sets = (*spec.study.set, *(s for _, level in cell for s in level), *drawn)
            rows.append(Row(len(rows), label, j, dict(params), sets))
    return rows
