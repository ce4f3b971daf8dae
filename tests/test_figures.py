"""Tests of Fig. 7-10 (repro.figures.fig7 ... fig10, sensor_figure, curves, results): layout,
line styles per the captions, units, the curves as plotted, unstable runs marked, saved from
stored runs without simulating, byte-reproducible."""

from __future__ import annotations

import re

import numpy as np
import pytest
import synthetic_runs as syn
from matplotlib.lines import Line2D

import repro.loop.simulate
import repro.model.plant
from repro.figures import style as figstyle
from repro.figures.curves import strip_text
from repro.figures.results import (
    FIGURES,
    draw_all,
    draw_figure,
    experiment_name,
    figure_curves,
    module,
    plot_figure,
)
from repro.runs.experiment import load_experiment, run_config, stored_signs
from repro.runs.store import RunStore


def lines_by_label(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


@pytest.mark.parametrize("n", FIGURES)
def test_every_axis_has_a_unit_and_a_title(n):
    fig = plot_figure(n, syn.figure_runs(n))
    axes = fig.get_axes()
    assert len(axes) == (2 if n < 10 else 3)
    for ax in axes:
        assert ax.get_title()
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert re.search(r"\((s|mm|m)\)$", label), (n, ax.get_title(), label)


@pytest.mark.parametrize("n", (7, 8, 9))
def test_sensor_figures_show_sensor_2_then_3_relative_to_start_in_mm(n):
    fig = plot_figure(n, syn.figure_runs(n))
    a, b = fig.get_axes()
    assert a.get_title() == "(a) Sensor 2" and b.get_title() == "(b) Sensor 3"
    assert a.get_ylabel() == "m2 - m2(0) (mm)" and b.get_ylabel() == "m3 - m3(0) (mm)"
    runs = syn.figure_runs(n)
    for c in figure_curves(n, runs):
        col = {"a": "m2", "b": "m3"}[c.panel]
        raw = runs[c.line].column(col)
        np.testing.assert_allclose(c.y, (raw - raw[0]) * 1e3, rtol=0, atol=1e-12)
        assert c.y[0] == 0.0


CAPTION_STYLES = {
    7: {"kd0": "--", "kdp8": "-"},
    8: {"nn": "-", "kd0": "--"},
    9: {"nn": "-", "kdp4-kdv0.25": "--"},
}


@pytest.mark.parametrize("n", (7, 8, 9))
def test_line_styles_follow_the_captions(n):
    mod = module(n)
    styles = {ln.run: ln.style["linestyle"] for ln in mod.LINES}
    assert styles == CAPTION_STYLES[n]
    fig = plot_figure(n, syn.figure_runs(n))
    for ax in fig.get_axes():
        by_label = lines_by_label(ax)
        for line in mod.LINES:
            assert by_label[line.legend].get_linestyle() == line.style["linestyle"]


def test_fig10_desired_solid_nn_dashed_without_nn_plus():
    fig = plot_figure(10, syn.figure_runs(10))
    a, b, c = fig.get_axes()
    la, lb = lines_by_label(a), lines_by_label(b)
    assert la["desired"].get_linestyle() == "-" and lb["desired"].get_linestyle() == "-"
    assert la["with NN (dash)"].get_linestyle() == "--"
    plus = lb["without NN (+)\nKdp = 4, Kdv = 0.25"]  # two lines: it fits inside the contour
    assert plus.get_marker() == "+" and plus.get_linestyle() == "None"
    assert "world frame" in a.get_xlabel() and "world frame" in a.get_ylabel()
    assert c.get_title().startswith("(c) not in the paper")


def test_fig10_end_point_is_shifted_by_its_static_offset_at_t0():
    runs = syn.figure_runs(10)
    curves = {c.key: c for c in figure_curves(10, runs)}
    nn = curves["a/nn"]
    desired = curves["a/desired"]
    assert nn.x[0] == pytest.approx(desired.x[0], abs=1e-15)
    assert nn.y[0] == pytest.approx(desired.y[0], abs=1e-15)
    # the synthetic deviation (0.5 mm on x) survives, the 20 mm sag does not
    assert np.max(np.abs(nn.y - desired.y)) < 1e-12
    assert 0.4e-3 < np.max(np.abs(nn.x - desired.x)) <= 0.5e-3 + 1e-12
    err = curves["c/nn"]
    np.testing.assert_allclose(err.y, np.abs(nn.x - desired.x) * 1e3, atol=1e-9)


def test_unstable_run_is_marked_where_it_stopped():
    runs = syn.figure_runs(8, nn={"status": "unstable", "stop": 3.5})
    fig = plot_figure(8, runs)
    for ax in fig.get_axes():
        crosses = [ln for ln in ax.get_lines() if ln.get_marker() == "X"]
        assert len(crosses) == 1
        assert crosses[0].get_xdata()[0] == pytest.approx(3.5)
        notes = [t.get_text() for t in ax.texts]
        assert any("nn: unstable at t = 3.50 s" in t for t in notes), notes
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "neural network (unstable at t = 3.50 s)" in legend
    stable = plot_figure(8, syn.figure_runs(8))
    assert not [ln for ax in stable.get_axes() for ln in ax.get_lines()
                if ln.get_marker() == "X"]


def test_failed_run_is_noted_not_a_crash():
    runs = syn.figure_runs(9)
    empty = runs["nn"].to_pandas().iloc[:0]
    runs["nn"] = runs["nn"].replaced(frame=empty, status="failed",
                                     reason="ValueError: boom")
    fig = plot_figure(9, runs)
    assert any("failed: ValueError: boom" in t.get_text() for t in fig.get_axes()[0].texts)


def test_missing_run_is_named():
    runs = syn.figure_runs(7)
    del runs["kdp8"]
    with pytest.raises(KeyError, match="'kdp8'"):
        plot_figure(7, runs)
    with pytest.raises(ValueError, match="no result figure 6"):
        module(6)


def test_curves_are_exactly_what_is_drawn():
    runs = syn.figure_runs(9)
    fig = plot_figure(9, runs)
    curves = {c.key: c for c in figure_curves(9, runs)}
    for ax, panel in zip(fig.get_axes(), "ab", strict=True):
        for line in module(9).LINES:
            drawn = lines_by_label(ax)[line.legend]
            c = curves[f"{panel}/{line.run}"]
            np.testing.assert_array_equal(drawn.get_xdata(), c.x)
            np.testing.assert_array_equal(drawn.get_ydata(), c.y)


def _stored(tmp_path, n):
    """Synthetic runs of Fig. n put in a store under the experiment's real configs."""
    store = RunStore(tmp_path / "data", code="test")
    exp = load_experiment(experiment_name(n))
    runs = syn.figure_runs(n)
    for spec in exp.runs:
        base = spec.label.split(".s")[0]  # an extra network seed: the same synthetic run
        cols = {k: v.to_numpy() for k, v in runs[base].to_pandas().items()}
        store.put(run_config(exp, spec, stored_signs(store)), cols, label=spec.label)
    return store


def test_draw_from_stored_runs_png_svg_reproducible_never_simulating(tmp_path, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("plotting must not simulate")

    stores = {n: _stored(tmp_path / f"s{n}", n) for n in FIGURES}
    monkeypatch.setattr(repro.model.plant.ExudynPlant, "__init__", forbidden)
    monkeypatch.setattr(repro.loop.simulate, "simulate", forbidden)
    from repro.runs.experiment import experiment_runs

    for n in FIGURES:
        runs = experiment_runs(load_experiment(experiment_name(n)), stores[n])
        first = draw_figure(n, runs, tmp_path / "one")
        second = draw_figure(n, runs, tmp_path / "two")
        assert [p.name for p in first] == [f"fig{n}.png", f"fig{n}.svg"]
        for a, b in zip(first, second, strict=True):
            assert a.read_bytes() == b.read_bytes(), a.name
        png = first[0].read_bytes()
        assert png.startswith(b"\x89PNG") and b"Software" not in png
        assert int.from_bytes(png[16:20], "big") == 1050
    assert not list((tmp_path / "one").glob(".*"))  # atomic writes left no temporary file


def test_draw_all_needs_stored_runs(tmp_path):
    with pytest.raises(LookupError, match="not stored"):
        draw_all(RunStore(tmp_path / "empty", code="test"), tmp_path / "figs")


def test_strip_text_leaves_no_text():
    with figstyle.style():
        fig = module(10).plot(syn.figure_runs(10, nn={"status": "unstable", "stop": 3.0}))
        strip_text(fig)
        fig.canvas.draw()
    for ax in fig.get_axes():
        assert not ax.get_title() and not ax.get_xlabel() and not ax.get_ylabel()
        assert ax.get_legend() is None and not ax.texts
        assert not any(t.get_visible() and t.get_text() for t in ax.get_xticklabels())
    assert any(isinstance(a, Line2D) for ax in fig.get_axes() for a in ax.get_lines())
