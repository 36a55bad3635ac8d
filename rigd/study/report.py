"""The markdown report of a study: for each metric and tank, each level of the compared axis
(the controllers, usually) with its median, IQR and worst case over the plants, and the
fraction of plants on which it ranks best. Lower is better for every metric. A run that did
not complete (a failed row, a safety trip, a driver fault) scores +inf in the median and IQR
and never ranks best; the worst case is that of the completed runs, and the runs that did not
complete are counted beside it.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

from .plan import Study

INF = math.inf


def _score(cols: dict[str, list[Any]], i: int, col: str) -> float:
    if cols["status"][i] != "ok" or cols["exit_code"][i] != 0:
        return INF
    v = cols[col][i]
    return float(v) if v is not None and math.isfinite(v) else INF


def _fmt(v: float) -> str:
    return "fail" if v == INF else f"{v:.4g}"


def stats(values: list[float]) -> dict[str, float]:
    """median and quartiles (numpy's linear method) of values that may hold +inf, and the
    worst finite value."""
    import numpy as np

    if not values:
        return {"median": math.nan, "q25": math.nan, "q75": math.nan, "worst": math.nan}
    big = 1e300  # inf would make the interpolation inf * 0 = nan
    q = np.quantile(np.minimum(np.asarray(values, dtype=float), big), [0.25, 0.5, 0.75])
    q25, med, q75 = (INF if x >= big / 2 else float(x) for x in q)
    finite = [v for v in values if v != INF]
    return {"median": med, "q25": q25, "q75": q75, "worst": max(finite) if finite else INF}


def summary(study: Study, cols: dict[str, list[Any]]) -> dict[str, Any]:
    """Per metric column, per group (the other axes' levels) and compared level: stats and the
    fraction of plants on which the level is best."""
    compare = study.compare
    others = [a.label for a in study.spec.grid if a.label != compare]
    n = study.base.rig.tanks
    out: dict[str, Any] = {}
    for m in study.spec.study.metrics:
        for t in range(1, n + 1):
            col = f"tank{t}.{m}"
            vals: dict[tuple, list[float]] = defaultdict(list)
            contests: dict[tuple, dict[str, float]] = defaultdict(dict)
            for i in range(len(cols["id"])):
                group = tuple(cols[o][i] for o in others)
                level = cols[compare][i] if compare else ""
                v = _score(cols, i, col)
                vals[(group, level)].append(v)
                contests[(group, cols["sample"][i])][level] = v
            wins: dict[tuple, float] = defaultdict(float)
            played: dict[tuple, int] = defaultdict(int)
            for (group, _), entrants in contests.items():
                best = min(entrants.values())
                if best == INF:
                    continue  # every level failed on this plant: no winner
                winners = [lv for lv, v in entrants.items() if v == best]
                for lv in entrants:
                    played[(group, lv)] += 1
                for lv in winners:
                    wins[(group, lv)] += 1.0 / len(winners)
            out[col] = {k: {**stats(v), "n": len(v), "failed": sum(x == INF for x in v),
                            "best": wins[k] / played[k] if played[k] else math.nan}
                        for k, v in vals.items()}
    return out


def render(study: Study, cols: dict[str, list[Any]], how: str) -> str:
    """The report as markdown; `how` says where and how the study ran."""
    s = summary(study, cols)
    compare = study.compare or "(runs)"
    others = [a.label for a in study.spec.grid if a.label != study.compare]
    n = study.base.rig.tanks
    total = len(cols["id"])
    status = defaultdict(int)
    for st in cols["status"]:
        status[st] += 1
    samples = study.spec.random.samples
    lines = [f"# Study `{study.name}`", "",
             f"`rigd study --config {study.path}` (base config `{study.base_path}`): "
             f"{total} runs, " + (f"{samples} random plants x " if samples else "") +
             f"{max(1, total // max(1, samples))} grid cells; {how}.", "",
             f"Runs: {status['ok']} completed or stopped, {status['failed']} failed"
             + (f", {status['missing']} not run" if status["missing"] else "") + ". "
             "Every figure is per tank and lower is better. A run that failed or ended on a "
             "fault (exit code != 0) counts as `fail` (+inf) in the median and IQR and never "
             "ranks best; *worst* is the worst completed run, *n/c* the runs not completed. "
             "*best* = the share of plants on which the level has the lowest value among the "
             f"levels of `{compare}` (ties shared; plants on which every level failed left "
             "out).", ""]
    for m in study.spec.study.metrics:
        lines += [f"## {m}", ""]
        head = [compare, *others]
        for t in range(1, n + 1):
            head += [f"tank {t} median", "IQR", "worst", "best"]
        head.append("n/c")
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        keys = list(s[f"tank1.{m}"])
        for key in sorted(keys, key=lambda k: (k[0], _order(study, k[1]))):
            group, level = key
            cells = [str(level), *map(str, group)]
            for t in range(1, n + 1):
                st = s[f"tank{t}.{m}"][key]
                cells += [_fmt(st["median"]), f"{_fmt(st['q25'])}-{_fmt(st['q75'])}",
                          _fmt(st["worst"]),
                          "" if math.isnan(st["best"]) else f"{100 * st['best']:.0f} %"]
            cells.append(str(s[f"tank1.{m}"][key]["failed"]))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += _effects(study, cols) + _failures(study, cols) + _reruns(study, cols, s)
    return "\n".join(lines)


def _effects(study: Study, cols: dict[str, list[Any]]) -> list[str]:
    """Which varied key moves each level's first metric: Pearson's r over the completed runs
    (a key that took the same values as another, e.g. one draw at two keys, shown once)."""
    import numpy as np

    keys, seen = [], set()
    for k in dict.fromkeys(k for r in study.rows for k in r.params):
        v = cols.get(k)
        if k == study.spec.random.seed_key or v is None or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            continue
        sig = tuple(v)
        if sig not in seen and len(set(v)) > 1:
            seen.add(sig)
            keys.append(k)
    if not keys:
        return []
    m = study.spec.study.metrics[0]
    out = [f"## What moves {m}", "",
           f"Pearson's r between each varied key and {m}, per level, over its completed runs "
           "(|r| near 1: the key explains the spread; near 0: it does not).", ""]
    levels = list(dict.fromkeys(cols[study.compare])) if study.compare else [""]
    for t in range(1, study.base.rig.tanks + 1):
        col = f"tank{t}.{m}"
        out += [f"| tank {t}: {study.compare or 'runs'} | " + " | ".join(keys) + " |",
                "|" + "---|" * (len(keys) + 1)]
        for lv in sorted(levels, key=lambda v: _order(study, v)):
            idx = [i for i in range(len(cols["id"])) if (not study.compare or cols[
                study.compare][i] == lv) and _score(cols, i, col) != INF]
            y = np.array([cols[col][i] for i in idx], dtype=float)
            cells = []
            for k in keys:
                x = np.array([cols[k][i] for i in idx], dtype=float)
                ok = len(idx) > 2 and x.std() > 0 and y.std() > 0
                cells.append(f"{np.corrcoef(x, y)[0, 1]:+.2f}" if ok else "")
            out.append(f"| {lv} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def _order(study: Study, level: str) -> int:
    """A level's position on its axis in the study file (the report keeps the file's order)."""
    for a in study.spec.grid:
        if a.label == study.compare:
            names = [lv for lv, _ in a.level_sets()]
            return names.index(level) if level in names else len(names)
    return 0


def _failures(study: Study, cols: dict[str, list[Any]]) -> list[str]:
    bad = [i for i in range(len(cols["id"])) if cols["status"][i] != "ok" or
           cols["exit_code"][i] != 0]
    if not bad:
        return []
    out = [f"## Runs that did not complete ({len(bad)})", "",
           "| row | cell | why | rerun |", "|---|---|---|---|"]
    for i in bad[:20]:
        row = study.rows[cols["id"][i]]
        why = cols["error"][i] or cols["stop_reason"][i] or cols["status"][i]
        cell = ", ".join(f"{k}={v}" for k, v in row.cell.items())
        out.append(f"| {row.id} | {cell} | {str(why).splitlines()[0][:160]} | "
                   f"`{study.command(row)}` |")
    if len(bad) > 20:
        out.append(f"\n... {len(bad) - 20} more: the table's `status`, `exit_code` and "
                   f"`error` columns.")
    return out + [""]


def _reruns(study: Study, cols: dict[str, list[Any]], s: dict[str, Any]) -> list[str]:
    """The command of each level's worst completed run on the first metric of the last tank."""
    m = study.spec.study.metrics[0]
    col = f"tank{study.base.rig.tanks}.{m}"
    worst: dict[Any, tuple[float, int]] = {}
    for i in range(len(cols["id"])):
        level = cols[study.compare][i] if study.compare else ""
        v = _score(cols, i, col)
        if v != INF and (level not in worst or v > worst[level][0]):
            worst[level] = (v, i)
    out = ["## Rerun any row on its own", "",
           "Every row's command is the table's `command` column (results.csv / "
           "results.parquet); it runs the row's exact config, a log included "
           f"(`rigd replay` it). The worst completed run of each level on {col}:", ""]
    for level, (v, i) in worst.items():
        out.append(f"- {level} ({_fmt(v)}, row {cols['id'][i]}): "
                   f"`{study.command(study.rows[cols['id'][i]])}`")
    return out + [""]
