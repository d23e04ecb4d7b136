"""``l1wbc sweep-plot``: heatmaps (two axes) or curves (one axis) of any metric, per controller.

The metric of a cell / point is the median over the rows whose status is ``"ok"``
(other axes, if any, are folded into that median and named in the title). Heatmaps share
one colour scale across controllers; curve panels each scale their own y axis. Rows that
diverged, timed out or failed are never averaged in: a heatmap cell where every row
failed is left blank and crossed, one where some failed is marked with a dot and their
count, and a curve marks the failed x values with a red cross at the top of its panel.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import LogNorm, Normalize  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402

from scenarios.schema import ScenarioError  # noqa: E402
from scenarios.sweep.store import read_manifest, read_results  # noqa: E402

NOT_METRICS = ("case_id", "controller", "status", "error", "wall_time_s")
LOG_RATIO = 20.0
"""Colour / y scales turn logarithmic when the plotted values span more than this factor."""


def plot_sweep(out: Path, metric: str = "rms_error_mm", x: str | None = None,
               y: str | None = None, path: Path | None = None) -> Path:
    """Draw ``metric`` of the sweep in ``out`` to a PNG and return its path."""
    out = Path(out)
    manifest = read_manifest(out)
    frame = read_results(out)
    axes = {a["key"]: a for a in manifest["axes"]}
    if frame.empty:
        raise ScenarioError("DIR", str(out), "holds no result rows yet")
    metrics = [c for c in frame.columns if c not in NOT_METRICS and c not in axes]
    if metric not in metrics:
        raise ScenarioError("--metric", metric, f"is not a metric of this sweep (metrics: "
                            f"{', '.join(metrics)})")
    for flag, key in (("--x", x), ("--y", y)):
        if key is not None and key not in axes:
            raise ScenarioError(flag, key, f"is not an axis of this sweep (axes: "
                                f"{', '.join(axes) or 'none'})")
    x, y, group = _choose(axes, x, y)
    folded = [k for k in axes if k not in (x, y, group)]
    controllers = [c for c in manifest["controllers"] if c in set(frame["controller"])]
    fig, panels = plt.subplots(1, len(controllers), figsize=(4.6 * len(controllers) + 0.8,
                               4.0), squeeze=False, constrained_layout=True)
    rows = {c: frame[frame["controller"] == c] for c in controllers}
    if y is not None:
        _heatmaps(fig, panels[0], rows, metric, x, y)
    else:
        _curves(panels[0], rows, metric, x, group, axes[x].get("scale") == "log")
    title = f"{manifest['name']}: {metric}"
    if folded:
        title += f" (median over {', '.join(folded)})"
    fig.suptitle(title, fontsize=10)
    path = Path(path) if path else out / f"sweep_{metric}.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _choose(axes: dict, x: str | None, y: str | None) -> tuple[str, str | None, str | None]:
    numeric = [k for k, a in axes.items() if a["kind"] in ("float", "int")]
    if x is None:
        if not numeric:
            raise ScenarioError("--x", None, "no numeric axis to plot against")
        x = numeric[0]
        if y is None and len(numeric) > 1:
            y = numeric[1]
    if y is not None:
        return x, y, None
    others = [k for k in axes if k != x]
    return x, None, (others[0] if others else None)


def _heatmaps(fig, panels, rows: dict[str, pd.DataFrame], metric: str, x: str, y: str) -> None:
    xs = sorted(set().union(*(set(r[x]) for r in rows.values())))
    ys = sorted(set().union(*(set(r[y]) for r in rows.values())))
    grids = {c: _grid(r, metric, x, y, xs, ys) for c, r in rows.items()}
    values = np.concatenate([g[0][np.isfinite(g[0])] for g in grids.values()])
    norm = _norm(values)
    image, size = None, max(4.0, min(12.0, 150.0 / max(len(xs), len(ys))))
    for ax, (name, (value, failed, total)) in zip(panels, grids.items(), strict=True):
        ax.set_facecolor("#dddddd")
        image = ax.imshow(np.ma.masked_invalid(value), origin="lower", aspect="auto",
                          cmap="viridis", norm=norm)
        for (j, i), v in np.ndenumerate(value):
            if failed[j, i] and failed[j, i] == total[j, i]:
                ax.plot(i, j, marker="x", color="red", markersize=size, mew=2)
            elif failed[j, i]:
                ax.plot(i, j, marker="o", color="red", markersize=size / 2)
                ax.text(i, j - 0.3, f"{failed[j, i]}/{total[j, i]}", color="red",
                        ha="center", va="center", fontsize=6)
            elif np.isfinite(v) and len(xs) * len(ys) <= 80:
                ax.text(i, j, f"{v:.3g}", color="black" if norm(v) > 0.6 else "white",
                        ha="center", va="center", fontsize=6)
        ax.set_xticks(range(len(xs)), [_label(v) for v in xs], fontsize=7, rotation=45)
        ax.set_yticks(range(len(ys)), [_label(v) for v in ys], fontsize=7)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(f"{name}  (red x: all diverged/failed)", fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=list(panels), label=metric, shrink=0.9)


def _grid(rows: pd.DataFrame, metric: str, x: str, y: str, xs: list, ys: list
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    value = np.full((len(ys), len(xs)), np.nan)
    failed = np.zeros((len(ys), len(xs)), int)
    total = np.zeros((len(ys), len(xs)), int)
    for (xv, yv), cell in rows.groupby([x, y]):
        i, j = xs.index(xv), ys.index(yv)
        ok = cell[cell["status"] == "ok"][metric].astype(float)
        total[j, i] = len(cell)
        failed[j, i] = len(cell) - len(ok)
        if ok.notna().any():
            value[j, i] = float(ok.median())
    return value, failed, total


def _curves(panels, rows: dict[str, pd.DataFrame], metric: str, x: str, group: str | None,
            log_x: bool) -> None:
    finite = pd.concat(rows.values())
    finite = finite[finite["status"] == "ok"][metric].astype(float)
    log_y = bool(len(finite) and finite.min() > 0 and finite.max() / finite.min() > LOG_RATIO)
    for ax, (name, r) in zip(panels, rows.items(), strict=True):
        groups = [(None, r)] if group is None else list(r.groupby(group))
        marked = False
        for value, g in groups:
            ok = g[g["status"] == "ok"]
            curve = ok.groupby(x)[metric].median().sort_index()
            label = name if group is None else f"{group.split('.')[-1]} = {value}"
            ax.plot(curve.index, curve.values, marker="o", markersize=3, label=label)
            bad = sorted(set(g.loc[g["status"] != "ok", x]))
            if bad:
                trans = blended_transform_factory(ax.transData, ax.transAxes)
                ax.plot(bad, [0.96] * len(bad), "x", color="red", markersize=8, mew=2,
                        transform=trans, label=None if marked else "diverged / failed")
                marked = True
        ax.set_xscale("log" if log_x else "linear")
        ax.set_yscale("log" if log_y else "linear")
        if not log_y:
            ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xlabel(x)
        ax.set_ylabel(metric)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)


def _norm(values: np.ndarray) -> Normalize:
    if len(values) == 0:
        return Normalize(0.0, 1.0)
    lo, hi = float(values.min()), float(values.max())
    if lo > 0 and hi / lo > LOG_RATIO:
        return LogNorm(lo, hi)
    return Normalize(lo, hi if hi > lo else lo + 1.0)


def _label(value) -> str:
    if isinstance(value, float):
        return f"{value:.3g}" if value == 0 or 1e-3 <= abs(value) < 1e4 else f"{value:.1e}"
    return str(value)

