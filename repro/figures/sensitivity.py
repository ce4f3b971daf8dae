"""The claim map over the assumed parameters (issue 7): for each claim and factor, the claim's
number against the factor's value with its threshold, each setting marked pass / fail / n/a;
and the two-factor maps. Reads a :class:`repro.studies.sensitivity.SensitivityResult`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from repro.analysis.claims import load_claims
from repro.analysis.metric_registry import name
from repro.figures.style import FORMATS, new_figure, save_figure, style
from repro.studies.sensitivity import FACTORS, SensitivityResult, nominal_value, thresholds

FIGURE_NAME = "sensitivity"
PAIRS_FIGURE_NAME = "sensitivity_pairs"
_MARK = {"pass": ("o", "#4daf4a"), "fail": ("X", "#e41a1c"), "n/a": ("s", "0.6")}
_VALUE = {"pd-gains-unstable": f"{name('joint_error')}\ngrowth (x K_d = 0)",
          "nn-beats-best-pd": f"NN (1 seed) / best PD\n{name('residual_vibration')}",
          "nn-damps-vs-rigid": f"NN (1 seed) / rigid\n{name('residual_vibration')}"}


def plot_sensitivity(result: SensitivityResult) -> Figure:
    """Rows: claims; columns: factors (one at a time, the nominal setting included)."""
    spec = result.spec
    claims = {c.id: c for c in load_claims(evidence="grid")}
    factors = list(spec.factors)
    n_r, n_c = len(spec.claims), len(factors)
    fig = new_figure(figsize=(2.6 * n_c + 0.6, 2.2 * n_r + 0.6))
    axes = np.atleast_2d(fig.subplots(n_r, n_c, squeeze=False))
    t = result.table
    for i, claim in enumerate(spec.claims):
        c = t[t.claim == claim]
        nominal = c[c.kind == "nominal"]
        for j, f in enumerate(factors):
            ax = axes[i, j]
            sel = c[(c.kind == "one-at-a-time") & c[f].notna()]
            xs = list(sel[f]) + [nominal_value(spec.params, f, spec.trajectory)] * len(nominal)
            vals = list(sel.value) + list(nominal.value)
            verdicts = list(sel.verdict) + list(nominal.verdict)
            order = np.argsort(xs)
            x_sorted = np.array(xs)[order]
            y_sorted = np.array(vals, dtype=float)[order]
            ax.plot(x_sorted, y_sorted, "-", color="0.5", linewidth=0.8)
            for x, y, v in zip(xs, vals, verdicts, strict=True):
                m, col = _MARK.get(v, _MARK["n/a"])
                if np.isfinite(y):
                    ax.plot(x, y, m, color=col, markersize=5)
                else:  # no number (e.g. the NN run unstable): marked at the bottom
                    ax.plot(x, 0.04, m, color=col, markersize=5,
                            transform=ax.get_xaxis_transform(), clip_on=False)
                    ax.text(x, 0.1, "no value", transform=ax.get_xaxis_transform(),
                            ha="center", fontsize=5.5, color=col)
            if xs:
                span = max(xs) - min(xs) or 1.0
                ax.set_xlim(min(xs) - 0.08 * span, max(xs) + 0.08 * span)
            for th in thresholds(claims[claim]):
                ax.axhline(th, color="k", linestyle="--", linewidth=0.8)
            if len(nominal):
                ax.axvline(nominal_value(spec.params, f, spec.trajectory), color="0.7",
                           linewidth=0.6)
            if i == n_r - 1:
                ax.set_xlabel(FACTORS[f])
            if j == 0:
                ax.set_ylabel(_VALUE.get(claim, "value"))
            if i == 0 and j == 0:
                ax.set_title("green o pass, red x fail; dashed: threshold; grey: nominal",
                             loc="left", fontsize=7)
        axes[i, n_c - 1].annotate(claim, (1.04, 0.5), xycoords="axes fraction",
                                  rotation=90, va="center", fontsize=7)
    return fig


def plot_pairs(result: SensitivityResult) -> Figure | None:
    """One pass/fail map per (pair, claim), the claim's number in each cell; None if the study
    has no pairs."""
    panels = [(pr, c) for pr in result.spec.pairs for c in pr.claims]
    if not panels:
        return None
    fig = new_figure(figsize=(4.4 * len(panels), 3.8))
    axes = np.atleast_1d(fig.subplots(1, len(panels), squeeze=False)[0])
    cmap = ListedColormap(["#e41a1c", "#4daf4a", "0.7"])
    for ax, (pr, claim) in zip(axes, panels, strict=True):
        verdicts = result.pair_grid(pr, claim)
        values = result.pair_grid(pr, claim, "value")
        measured = result.pair_grid(pr, claim, "measured")
        code = np.vectorize(lambda v: {"fail": 0, "pass": 1}.get(v, 2))(verdicts).astype(float)
        ax.imshow(code, origin="lower", cmap=cmap, vmin=-0.5, vmax=2.5, aspect="auto")
        xs, ys = result.spec.factors[pr.x], result.spec.factors[pr.y]
        for i in range(len(ys)):
            for j in range(len(xs)):
                v = values[i, j]
                if isinstance(v, float) and np.isfinite(v):
                    text = f"{v:.2f}"
                else:  # e.g. "NN run unstable"
                    text = "unstable" if "unstable" in str(measured[i, j]) else "-"
                ax.text(j, i, text, ha="center", va="center", fontsize=7, color="w")
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
        ax.set_xlabel(FACTORS[pr.x])
        ax.set_ylabel(FACTORS[pr.y])
        ax.grid(False)
        ax.set_title(f"{claim}: green pass, red fail, grey n/a\n"
                     f"(number: {_VALUE.get(claim, 'value')})")
    return fig


def draw_sensitivity(result: SensitivityResult, out_dir: str | Path,
                     formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Save ``sensitivity.<fmt>`` and, if the study has pairs, ``sensitivity_pairs.<fmt>``."""
    with style():
        paths = save_figure(plot_sensitivity(result), out_dir, FIGURE_NAME, formats)
        pairs = plot_pairs(result)
        if pairs is not None:
            paths += save_figure(pairs, out_dir, PAIRS_FIGURE_NAME, formats)
    return paths
