"""The report's PNG figures (matplotlib, Agg), byte-stable: the same numbers give the same file.

    save_grouped_bars(path, title=..., groups=..., series=..., ylabel=...) -> Path
    save_stage_bars(path, title=..., stages=..., kinds=...) -> Path

Determinism: each figure is a ``matplotlib.figure.Figure`` drawn on its own Agg canvas (no pyplot
state, no interactive backend), at a fixed size and resolution, under matplotlib's default style
(whatever a ``matplotlibrc`` on the machine says) with the bundled DejaVu Sans font, and saved
without the PNG ``Software`` text chunk; PNG files carry no time stamp. matplotlib is imported
here only, and this module only by the report (``gmark --help`` does not load it).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

SIZE_IN = (11.0, 4.8)
DPI = 100
_STYLE = {**mpl.rcParamsDefault, "font.family": "DejaVu Sans", "font.size": 9.0,
          "axes.grid": True, "grid.alpha": 0.3, "axes.axisbelow": True}
_STAGE_COLOURS = {"kg": "#4C72B0", "heads": "#DD8452", "rdf": "#55A868"}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI, metadata={"Software": None})
    return path


def save_grouped_bars(
    path: str | Path,
    *,
    title: str,
    groups: Sequence[str],
    series: Sequence[tuple[str, Sequence[float | None]]],
    ylabel: str,
    note: str = "",
    panels: Sequence[int] | None = None,
) -> Path:
    """One cluster of bars per group (x), one bar per series in each; a missing value (None) is
    marked "–" on the axis, a zero "0". ``panels``: how many consecutive groups each panel holds,
    each panel with its own y scale (default: one panel)."""
    sizes = list(panels) if panels else [len(groups)]
    if sum(sizes) != len(groups) or min(sizes) < 1:
        raise ValueError(f"panels {sizes} must split the {len(groups)} groups")
    with mpl.rc_context(_STYLE):
        colours = mpl.rcParams["axes.prop_cycle"].by_key()["color"]
        fig = Figure(figsize=SIZE_IN, dpi=DPI)
        axes = fig.subplots(1, len(sizes), squeeze=False, width_ratios=sizes)[0]
        width = 0.8 / max(len(series), 1)
        first = 0
        for ax, size in zip(axes, sizes, strict=True):
            x = np.arange(size, dtype=float)
            for k, (name, values) in enumerate(series):
                pos = x - 0.4 + width * (k + 0.5)
                part = values[first : first + size]
                have = [i for i, v in enumerate(part) if v is not None]
                colour = colours[k % len(colours)]
                ax.bar(pos[have], [float(v) for v in part if v is not None], width=width,
                       label=name, color=colour)
                for i, v in enumerate(part):
                    if v is None or v == 0:  # no bar to see: say which
                        ax.text(pos[i], 0.0, "–" if v is None else "0", ha="center", va="bottom",
                                fontsize=6, color="0.4" if v is None else colour)
            ax.set_xticks(x, list(groups[first : first + size]), rotation=20, ha="right")
            first += size
        axes[0].set_ylabel(ylabel)
        fig.suptitle(title, fontsize=10)
        axes[-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0))
        if note:
            fig.text(0.01, 0.01, note, fontsize=7, color="0.3")
        fig.tight_layout(rect=(0.0, 0.04 if note else 0.0, 1.0, 1.0))
        return _save(fig, Path(path))


def save_stage_bars(
    path: str | Path,
    *,
    title: str,
    stages: Sequence[tuple[str, float, float]],
    kinds: Sequence[str],
    note: str = "",
) -> Path:
    """Horizontal bars of the median ms per scene of each stage (label, median, p90), the p90 as
    a whisker; ``kinds`` colours each bar: ``kg``, ``heads`` or ``rdf``."""
    with mpl.rc_context(_STYLE):
        fig = Figure(figsize=SIZE_IN, dpi=DPI)
        ax = fig.add_subplot(1, 1, 1)
        y = np.arange(len(stages), dtype=float)[::-1]
        med = np.array([m for _, m, _ in stages])
        p90 = np.array([p for _, _, p in stages])
        ax.barh(y, med, color=[_STAGE_COLOURS[k] for k in kinds], height=0.6)
        ax.set_xlim(0.0, 1.12 * float(max(p90.max(initial=0.0), med.max(initial=0.0), 1e-3)))
        ax.errorbar(med, y, xerr=[np.zeros_like(med), np.maximum(p90 - med, 0.0)], fmt="none",
                    ecolor="0.25", capsize=3, lw=0.8)
        for yi, m in zip(y, med, strict=True):
            ax.text(m, yi + 0.32, f" {m:.2f}", va="center", fontsize=7)
        ax.set_yticks(y, [s for s, _, _ in stages])
        ax.set_xlabel("ms per scene (bar: median, whisker: 90th percentile)")
        ax.set_title(title)
        handles = [Patch(color=c, label=lab) for lab, c in
                   (("parse + KG stages", _STAGE_COLOURS["kg"]), ("heads (in memory)",
                    _STAGE_COLOURS["heads"]), ("RDF path", _STAGE_COLOURS["rdf"]))]
        ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0))
        if note:
            fig.text(0.01, 0.01, note, fontsize=7, color="0.3")
        fig.tight_layout(rect=(0.0, 0.04 if note else 0.0, 1.0, 1.0))
        return _save(fig, Path(path))
