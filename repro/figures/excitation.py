"""The excitation study's figure (issue 12 section 2): residual vibration after T1 against the
move time, one curve per velocity profile, the sensors' noise floor drawn and the designed
durations marked. Reads a :class:`repro.studies.excitation.ExcitationStudy`; never simulates.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from repro.analysis.metric_registry import label, value_text
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.studies.excitation import ExcitationStudy

FIGURE_NAME = "excitation"


def plot_excitation(study: ExcitationStudy) -> Figure:
    """Raw residual RMS (noise included) after the motion, in mm, on a log axis."""
    fig = new_figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    t = study.table
    for k, profile in enumerate(study.spec.profiles):
        rows = t[t.profile == profile]
        raw = (rows.residual_raw_mm if "residual_raw_mm" in rows
               else rows.residual_to_noise * rows.noise_mm)
        x = rows.move_s if "move_s" in rows else rows.move_time_s
        ax.plot(x, raw, "o-", color=f"C{k}", label=profile)
    noise = t.noise_mm.dropna()
    if len(noise):
        ax.axhline(float(noise.iloc[0]), color="k", linestyle="--", linewidth=0.9,
                   label=value_text("noise_floor", 1e-3 * float(noise.iloc[0])))
    tr = study.spec.params.trajectories
    for name, x in (("T1-fast", tr.t1_fast_move_time), ("T1-slow", tr.t1_slow_move_time)):
        ax.axvline(x, color="0.5", linewidth=0.8)
        ax.annotate(f"{name} ({tr.profile})", (x, 1.0), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("duration of each T1 move (s)")
    ax.set_ylabel(f"{label('excitation_rms')}\nwindow {study.spec.window:g} s after the motion")
    ax.set_title("T1 under rigid-body control only: excitation against move time")
    ax.legend(fontsize=8)
    return fig


def draw_excitation(study: ExcitationStudy, out_dir: str | Path,
                    formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Save :func:`plot_excitation` as ``<out_dir>/excitation.<format>``."""
    with style():
        return save_figure(plot_excitation(study), out_dir, FIGURE_NAME, formats)
