"""Tests of repro.figures (style, reproducible saving) and Fig. 6 (the trajectories)."""

from __future__ import annotations

import re

import matplotlib
import numpy as np
import pytest

import repro.loop.simulate
import repro.model.plant
from repro.figures import style as figstyle
from repro.figures.fig6 import FIGURE_NAME, draw_fig6, fig6_data, plot_fig6
from repro.model.params import load_params

P = load_params()


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """Fig. 6 drawn twice into two directories."""
    out = [tmp_path_factory.mktemp(f"fig6_{i}") for i in range(2)]
    return [draw_fig6(P, d) for d in out]


def test_fig6_is_written_as_png_and_svg(drawn):
    paths = drawn[0]
    assert [p.name for p in paths] == [f"{FIGURE_NAME}.png", f"{FIGURE_NAME}.svg"]
    png, svg = (p.read_bytes() for p in paths)
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 20_000
    assert b"<svg" in svg[:1000]
    # 7 x 5 in at 150 dpi (figures/matplotlibrc)
    assert int.from_bytes(png[16:20], "big") == 1050 and int.from_bytes(png[20:24], "big") == 750
    assert not list(paths[0].parent.glob(".*"))  # no temporary files left


def test_saves_are_byte_reproducible_without_software_metadata(drawn):
    for first, second in zip(*drawn, strict=True):
        assert first.read_bytes() == second.read_bytes(), first.name
    png, svg = (p.read_bytes() for p in drawn[0])
    assert b"Software" not in png and b"matplotlib" not in png.lower()
    assert b"<dc:date>" not in svg and b"Matplotlib v" not in svg


def test_every_axis_has_a_unit():
    with figstyle.style():
        fig = plot_fig6(P)
    axes = fig.get_axes()
    assert len(axes) == 4
    for ax in axes:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert re.search(r"\(\S+\)$", label), (ax.get_title(), label)
        assert ax.get_title()


def test_curves_are_the_trajectories():
    data = fig6_data(P)
    tr = P.trajectories
    for name in ("T1-slow", "T1-fast"):
        np.testing.assert_allclose(data.theta[name][:, 1].max(), tr.t1_move[1], atol=1e-12)
        np.testing.assert_allclose(data.theta[name][:, 2].min(), tr.t1_move[2], atol=1e-12)
    path = data.t2_path
    np.testing.assert_allclose(path[0], path[-1], atol=1e-12)  # closed
    # the extremes fall between the figure's samples: r (1 - cos(dphi / 2)) of its spacing
    np.testing.assert_allclose(np.ptp(path[:, 2]), 2 * tr.t2_radius, atol=2e-5)


def test_plotting_never_simulates(monkeypatch, tmp_path):
    def forbidden(*args, **kwargs):
        raise AssertionError("plotting must not simulate")

    monkeypatch.setattr(repro.model.plant.ExudynPlant, "__init__", forbidden)
    monkeypatch.setattr(repro.loop.simulate, "simulate", forbidden)
    assert len(draw_fig6(P, tmp_path, formats=("png",))) == 1


def test_style_is_pinned_and_restored(tmp_path):
    matplotlib.rcParams["font.size"] = 23.0  # a user's own setting
    try:
        with figstyle.style():
            rc = matplotlib.rcParams
            assert rc["font.size"] == 8.0
            assert rc["font.sans-serif"][0] == "DejaVu Sans"
            assert list(rc["figure.figsize"]) == [7.0, 5.0] and rc["savefig.dpi"] == 150
            assert rc["svg.hashsalt"] == "repro"
        assert matplotlib.rcParams["font.size"] == 23.0
    finally:
        matplotlib.rcParams["font.size"] = matplotlib.rcParamsDefault["font.size"]
    with pytest.raises(ValueError, match="unsupported figure format"):
        figstyle.save_figure(figstyle.new_figure(), tmp_path, "x", formats=("bmp",))
    assert not list(tmp_path.iterdir())
