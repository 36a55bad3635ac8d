"""A study's figures (matplotlib, the tools extra): a box plot per metric and tank over the
compared levels, and the Pareto view, ss_eRMS against ||u||2 for every completed run, each
level's median marked and the levels whose medians no other level beats on both circled."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .plan import Study


def _levels(study: Study, cols: dict[str, list[Any]]) -> list[str]:
    if study.compare is None:
        return [""]
    seen = list(dict.fromkeys(cols[study.compare]))
    for a in study.spec.grid:
        if a.label == study.compare:
            order = [lv for lv, _ in a.level_sets()]
            return sorted(seen, key=lambda v: order.index(v) if v in order else len(order))
    return seen


def _values(study: Study, cols: dict[str, list[Any]], level: str, *names: str
            ) -> list[tuple[float, ...]]:
    """(col values...) of the level's completed runs where each is finite."""
    out = []
    for i in range(len(cols["id"])):
        if (study.compare is None or cols[study.compare][i] == level) and \
                cols["status"][i] == "ok" and cols["exit_code"][i] == 0:
            v = tuple(cols[c][i] for c in names)
            if all(x is not None and math.isfinite(x) for x in v):
                out.append(tuple(float(x) for x in v))
    return out


def write(study: Study, cols: dict[str, list[Any]], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = _levels(study, cols)
    n = study.base.rig.tanks
    metrics = study.spec.study.metrics
    paths = []
    fig, axes = plt.subplots(len(metrics), n, figsize=(5.5 * n, 2.8 * len(metrics)),
                             squeeze=False)
    for r, m in enumerate(metrics):
        for t in range(n):
            ax = axes[r][t]
            data = [[v for v, in _values(study, cols, lv, f"tank{t + 1}.{m}")] for lv in levels]
            keep = [(lv, d) for lv, d in zip(levels, data) if d]
            if keep:
                ax.boxplot([d for _, d in keep], tick_labels=[lv for lv, _ in keep],
                           whis=(0, 100), showfliers=False)
            ax.set_title(f"tank {t + 1}: {m}", fontsize=9)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"{study.name}: each level over the plants (whiskers: min-max)", fontsize=10)
    fig.tight_layout()
    paths.append(out / "box.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, n, figsize=(6 * n, 4.5), squeeze=False)
    for t in range(n):
        ax = axes[0][t]
        medians = {}
        for k, lv in enumerate(levels):
            xy = _values(study, cols, lv, f"tank{t + 1}.u_norm2", f"tank{t + 1}.ss_erms")
            if not xy:
                continue
            x, y = [a for a, _ in xy], [b for _, b in xy]
            c = f"C{k % 10}"
            ax.scatter(x, y, s=6, alpha=0.35, color=c, label=lv)
            mx, my = sorted(x)[len(x) // 2], sorted(y)[len(y) // 2]
            medians[lv] = (mx, my)
            ax.scatter([mx], [my], s=70, color=c, edgecolor="k", marker="D")
        for lv, (mx, my) in medians.items():
            if not any(ox <= mx and oy <= my and (ox, oy) != (mx, my)
                       for o, (ox, oy) in medians.items() if o != lv):
                ax.scatter([mx], [my], s=220, facecolor="none", edgecolor="k")
        ax.set_xlabel(f"||u{t + 1}||2 (0.1 s samples)")
        ax.set_ylabel(f"ss_eRMS tank {t + 1} [cm]")
        ax.set_title(f"tank {t + 1}: diamonds are medians, circled: not dominated",
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, markerscale=2)
    fig.tight_layout()
    paths.append(out / "pareto.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
