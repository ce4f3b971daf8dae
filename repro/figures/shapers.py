"""The input shapers' sensitivity curves (issue 26 item 2): residual vibration V against the
mode's frequency for each shaper designed from the modes identified at the rest pose, the
identified modes marked, and the range each mode's frequency covers over the poses of T1 and T2
(the model's, :mod:`repro.studies.resonance`) shaded: a shaper designed at one pose is judged
over the poses the motion meets. Plots the study's tables only."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from repro.analysis.metric_registry import label
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.studies.resonance import ResonanceStudy

FIGURE_NAME = "shapers"


def plot_shapers(study: ResonanceStudy) -> Figure:
    fig = new_figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    c = study.curves
    for k, kind in enumerate(col for col in c.columns if col != "f_hz"):
        ax.plot(c.f_hz, 100 * c[kind], color=f"C{k}", label=kind)
    for motion, hatch in (("T1", "//"), ("T2", "\\\\")):
        rows = study.spread[study.spread.motion == motion]
        for i, r in enumerate(rows.itertuples()):
            ax.axvspan(r.min_hz, r.max_hz, facecolor="none", edgecolor="0.6", hatch=hatch,
                       linewidth=0.0, label=f"{motion} poses (model)" if i == 0 else None)
    for i, m in enumerate(study.designed[0]):
        ax.axvline(m.natural_frequency, color="k", linestyle=":", linewidth=0.9,
                   label="identified at rest" if i == 0 else None)
    tol = study.spec.params.trajectories.shaper_tolerance
    ax.axhline(100 * tol, color="0.3", linestyle="--", linewidth=0.8,
               label=f"EI tolerance {100 * tol:g} %")
    ax.set_xlim(c.f_hz.min(), c.f_hz.max())
    ax.set_ylim(0.0, 100.0)
    ax.set_xlabel("mode frequency (Hz)")
    ax.set_ylabel(label("shaper_residual", "%"))
    ax.set_title("Input shapers' sensitivity (damping of the first identified mode)")
    ax.legend(fontsize=7, ncol=2)
    return fig


def draw_shapers(study: ResonanceStudy, out_dir: str | Path,
                 formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Save :func:`plot_shapers` as ``<out_dir>/shapers.<format>``."""
    with style():
        return save_figure(plot_shapers(study), out_dir, FIGURE_NAME, formats)
