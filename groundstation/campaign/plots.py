"""A campaign's plots, from its result rows:

- histograms.png: each metric over the runs that flew the whole duration;
- metrics_vs_keys.png: each metric against each varied numeric key (runs lost marked apart,
  at the metrics they had when lost);
- success.png: the success region over two varied numeric keys (every run a dot, kept or
  lost), the two that separate kept from lost runs best, when the campaign varies two.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from groundstation.analysis.figures import _save
from groundstation.campaign.runner import METRICS

PLOTTED = tuple(m for m in METRICS if m != "t_end") + ("sat_steps",)


def _numeric(rows: list[dict[str, Any]], col: str) -> bool:
    return all(isinstance(r.get(col), (int, float)) and not isinstance(r.get(col), bool)
               for r in rows)


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def histograms(path: Path, rows: list[dict[str, Any]]) -> None:
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["ok"]]
    n = len(PLOTTED)
    ncol = 4
    fig, axes = plt.subplots(math.ceil(n / ncol), ncol, figsize=(13, 2.6 * math.ceil(n / ncol)))
    for ax, m in zip(axes.flat, PLOTTED):
        vals = [r[m] for r in ok if _finite(r[m])]
        ax.hist(vals, bins=min(30, max(5, len(vals) // 3 or 1)))
        ax.set_title(m, fontsize=9)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(f"metrics of the {len(ok)} runs that flew the whole duration "
                 f"({len(rows) - len(ok)} lost)")
    fig.tight_layout()
    _save(fig, path)


def metrics_vs_keys(path: Path, rows: list[dict[str, Any]], keys: list[str]) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(PLOTTED), len(keys), figsize=(3.2 * len(keys) + 1,
                                                              1.9 * len(PLOTTED)),
                             squeeze=False, sharex="col")
    for i, m in enumerate(PLOTTED):
        for j, k in enumerate(keys):
            ax = axes[i][j]
            for ok, style in ((True, "o"), (False, "x")):
                pts = [(r[k], r[m]) for r in rows if r["ok"] is ok and _finite(r[m])]
                if pts:
                    ax.plot(*zip(*pts), style, ms=3, color="C0" if ok else "C3",
                            label="flew" if ok else "lost")
            if j == 0:
                ax.set_ylabel(m, fontsize=8)
            if i == len(PLOTTED) - 1:
                ax.set_xlabel(k, fontsize=8)
            ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def success(path: Path, rows: list[dict[str, Any]], kx: str, ky: str) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    for ok, style, label in ((True, "o", "flew the whole duration"), (False, "x", "lost")):
        pts = [(r[kx], r[ky]) for r in rows if r["ok"] is ok]
        if pts:
            ax.plot(*zip(*pts), style, ms=4, color="C0" if ok else "C3", label=label)
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    ax.set_title("success region")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def separation(rows: list[dict[str, Any]], key: str) -> float:
    """How far apart a key's values are in the runs kept and the runs lost: the difference of
    their means over the key's standard deviation (0 when no run, or every run, was lost)."""
    ok = [r[key] for r in rows if r["ok"]]
    lost = [r[key] for r in rows if not r["ok"]]
    vals = ok + lost
    if not ok or not lost:
        return 0.0
    mean = sum(vals) / len(vals)
    sd = math.sqrt(sum((v - mean) ** 2 for v in vals) / len(vals))
    return abs(sum(ok) / len(ok) - sum(lost) / len(lost)) / sd if sd > 0 else 0.0


def draw_all(out: Path, rows: list[dict[str, Any]], keys: list[str]) -> list[str]:
    """Every plot the rows allow; returns their file names. The success region is drawn over
    the two keys that separate the runs kept from the runs lost best (``separation``)."""
    numeric = [k for k in keys if _numeric(rows, k) and len({r[k] for r in rows}) > 1]
    names = ["histograms.png"]
    histograms(out / names[0], rows)
    if numeric:
        names.append("metrics_vs_keys.png")
        metrics_vs_keys(out / names[-1], rows, numeric)
    if len(numeric) >= 2:
        names.append("success.png")
        kx, ky = sorted(numeric, key=lambda k: -separation(rows, k))[:2]
        success(out / names[-1], rows, kx, ky)
    return names
