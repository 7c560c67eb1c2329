"""PNG figures of a study (matplotlib, the `report` extra; figures made without pyplot's global state):
- distributions.png: per controller, box plots of IAE, ITAE and ISV (those kept) per joint;
- heatmap_CONTROLLER.png: with two or more grid axes, the mean IAE per joint over the first two;
- failure_rate.png: per axis, the failure rate of each controller over the axis's values (a grid
  axis's own values, a random axis's in deciles)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sofntsm.study.study_file import Study
from sofntsm.study.summary import SUMMARIZED
from sofntsm.study.table import failed

DPI = 120
RANDOM_BINS = 10


def _figure(width_in: float, height_in: float) -> Figure:
    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _column(table: pa.Table, name: str) -> np.ndarray:
    return np.array(table.column(name).to_pylist(), dtype=object if name == "controller" else float)


def distributions(study: Study, table: pa.Table, controllers, n_joints: int, path: Path) -> Path | None:
    kept = [(name, label) for name, label in SUMMARIZED if name in study.metrics]
    if not kept:
        return None
    names, ok = _column(table, "controller"), ~np.array(failed(table), dtype=bool)
    figure = _figure(4 * n_joints, 3 * len(kept))
    axes = figure.subplots(len(kept), n_joints, squeeze=False)
    for row, (name, label) in enumerate(kept):
        for j in range(n_joints):
            values = _column(table, f"{name}_joint{j + 1}")
            data = [values[(names == c) & ok & np.isfinite(values)] for c in controllers]
            axis = axes[row][j]
            axis.boxplot(data, tick_labels=list(controllers))
            axis.set_title(f"{label}, joint {j + 1}", fontsize=9)
            axis.tick_params(labelsize=8)
    figure.savefig(path, dpi=DPI)
    return path


def heatmaps(study: Study, table: pa.Table, controllers, n_joints: int, folder: Path) -> list[Path]:
    grid = [axis for axis in study.axes if axis.is_grid]
    if len(grid) < 2 or "iae" not in study.metrics:
        return []
    first, second = grid[:2]
    names, ok = _column(table, "controller"), ~np.array(failed(table), dtype=bool)
    xs, ys = np.array(table.column(first.key).to_pylist(), dtype=object), np.array(table.column(second.key).to_pylist(), dtype=object)
    paths = []
    for controller in controllers:
        figure = _figure(4.5 * n_joints, 3.8)
        axes = figure.subplots(1, n_joints, squeeze=False)[0]
        for j in range(n_joints):
            iae = _column(table, f"iae_joint{j + 1}")
            cells = np.full((len(second.values), len(first.values)), np.nan)
            for a, x in enumerate(first.values):
                for b, y in enumerate(second.values):
                    chosen = (names == controller) & ok & (xs == x) & (ys == y) & np.isfinite(iae)
                    if chosen.any():
                        cells[b, a] = iae[chosen].mean()
            image = axes[j].imshow(cells, origin="lower", aspect="auto", cmap="viridis")
            axes[j].set_xticks(range(len(first.values)), [f"{v:g}" if isinstance(v, float) else str(v) for v in first.values],
                               fontsize=7)
            axes[j].set_yticks(range(len(second.values)), [f"{v:g}" if isinstance(v, float) else str(v) for v in second.values],
                               fontsize=7)
            axes[j].set_xlabel(first.key, fontsize=8)
            axes[j].set_ylabel(second.key, fontsize=8)
            axes[j].set_title(f"{controller}: mean IAE (rad s), joint {j + 1}", fontsize=9)
            figure.colorbar(image, ax=axes[j])
        path = folder / f"heatmap_{controller}.png"
        figure.savefig(path, dpi=DPI)
        paths.append(path)
    return paths


def failure_rates(study: Study, table: pa.Table, controllers, path: Path) -> Path | None:
    if not study.axes:
        return None
    names, bad = _column(table, "controller"), np.array(failed(table), dtype=bool)
    figure = _figure(4 * len(study.axes), 3)
    axes = figure.subplots(1, len(study.axes), squeeze=False)[0]
    for axis, plot in zip(study.axes, axes):
        values = table.column(axis.key).to_pylist()
        if axis.is_grid:
            labels = list(axis.values)
            groups = [np.array([v == label for v in values]) for label in labels]
            ticks = [f"{v:g}" if isinstance(v, float) else str(v) for v in labels]
        else:
            numbers = np.array(values, dtype=float)
            edges = np.quantile(numbers, np.linspace(0, 1, RANDOM_BINS + 1))
            bins = np.clip(np.searchsorted(edges, numbers, side="right") - 1, 0, RANDOM_BINS - 1)
            groups = [bins == k for k in range(RANDOM_BINS)]
            ticks = [f"{(edges[k] + edges[k + 1]) / 2:.3g}" for k in range(RANDOM_BINS)]
        width = 0.8 / len(controllers)
        for c, controller in enumerate(controllers):
            rates = [bad[group & (names == controller)].mean() if (group & (names == controller)).any() else np.nan
                     for group in groups]
            plot.bar(np.arange(len(groups)) + c * width, rates, width, label=controller)
        plot.set_xticks(np.arange(len(groups)) + 0.4 - width / 2, ticks, fontsize=7, rotation=45)
        plot.set_ylim(0, 1)
        plot.set_xlabel(axis.key, fontsize=8)
        plot.set_ylabel("failure rate", fontsize=8)
    axes[0].legend(fontsize=7)
    figure.savefig(path, dpi=DPI)
    return path


def write_plots(study: Study, table: pa.Table, controllers, n_joints: int, folder: Path) -> list[Path]:
    if table.num_rows == 0:
        return []
    folder.mkdir(parents=True, exist_ok=True)
    written = [distributions(study, table, controllers, n_joints, folder / "distributions.png"),
               *heatmaps(study, table, controllers, n_joints, folder),
               failure_rates(study, table, controllers, folder / "failure_rate.png")]
    return [path for path in written if path is not None]
