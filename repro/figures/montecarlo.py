"""Distributions of the robustness Monte Carlo (issue 7): residual vibration and RMS joint
error per controller (NN, best PD, rigid only) over the perturbed plants, and the paired
ratios per sample. Reads a :class:`repro.studies.montecarlo.MonteCarloResult`; never simulates.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from repro.analysis.metric_registry import label
from repro.analysis.metric_registry import name as metric_name
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.studies.montecarlo import MonteCarloResult, controller_names, pd_label

FIGURE_NAME = "montecarlo"


def _distribution(ax: Axes, result: MonteCarloResult, column: str, scale: float,
                  ylabel: str, title: str) -> None:
    s = result.samples
    data, labels = [], []
    rng = np.random.default_rng(0)  # fixed jitter: the same figure every time
    for k, (ctrl, name) in enumerate(controller_names(result.spec).items()):
        rows = s[s.controller == ctrl]
        ok = rows[rows.status == "ok"][column].to_numpy(dtype=float) * scale
        data.append(ok)
        bad = int((rows.status != "ok").sum())
        labels.append(f"{name}\n({len(ok)} stable" + (f", {bad} not)" if bad else ")"))
        if len(ok):
            ax.plot(k + 1 + rng.uniform(-0.12, 0.12, len(ok)), ok, "o", color=f"C{k}",
                    markersize=3, alpha=0.8)
    ax.boxplot([d if len(d) else [np.nan] for d in data], widths=0.5, showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels)
    ax.set_ylabel(ylabel)
    ax.set_title(title)


def plot_montecarlo(result: MonteCarloResult) -> Figure:
    """(a) vibration, (b) joint error per controller, (c) paired ratios per sample."""
    fig = new_figure(figsize=(12.0, 4.2))
    ax_v, ax_e, ax_r = fig.subplots(1, 3)
    n = result.spec.samples
    kdp, kdv = result.pd_gains
    pd_ = pd_label(result.spec)
    _distribution(ax_v, result, "vibration_m", 1e3, label("residual_vibration"),
                  f"(a) residual vibration after the motion, {n} samples")
    _distribution(ax_e, result, "joint_error_rad", 1e3, label("joint_error"),
                  f"(b) RMS joint-2/3 error ({pd_}: K_dp = {kdp:g}, K_dv = {kdv:g})")
    s = result.samples
    wide = s.pivot(index="sample", columns="controller", values="vibration_m")
    status = s.pivot(index="sample", columns="controller", values="status")
    pairs = [("nn", "pd", f"NN / {pd_}"), ("nn", "none", "NN / rigid"),
             ("pd", "none", f"{pd_} / rigid")]
    rng = np.random.default_rng(1)
    for k, (a, b, _) in enumerate(pairs):
        ok = (status[a] == "ok") & (status[b] == "ok")
        ratio = (wide[a] / wide[b])[ok].to_numpy(dtype=float)
        if len(ratio):
            ax_r.plot(k + 1 + rng.uniform(-0.12, 0.12, len(ratio)), ratio, "o",
                      color=f"C{k + 3}", markersize=3)
            ax_r.boxplot([ratio], positions=[k + 1], widths=0.5, showfliers=False)
    ax_r.axhline(1.0, color="k", linewidth=0.8)
    ax_r.axhline(0.5, color="r", linewidth=0.8, linestyle="--")
    ax_r.set_xticks(range(1, len(pairs) + 1), [p[2] for p in pairs])
    ax_r.set_xlim(0.4, len(pairs) + 0.6)
    ax_r.set_ylabel(f"{metric_name('residual_vibration')} ratio\nsame perturbed plant (-)")
    ax_r.set_title("(c) paired ratios (both runs stable); dashed: 0.5,\n"
                   "the threshold of 'the NN damps' (NN / rigid)")
    return fig


def draw_montecarlo(result: MonteCarloResult, out_dir: str | Path,
                    formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Save :func:`plot_montecarlo` as ``<out_dir>/montecarlo.<format>``."""
    with style():
        return save_figure(plot_montecarlo(result), out_dir, FIGURE_NAME, formats)
