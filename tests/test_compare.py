"""Tests of repro.compare: digitized CSVs written here from known curves are read, matched and
scored (time shift, RMS after alignment, amplitude ratio, frequency, decay), and overlaid."""

from __future__ import annotations

import math

import numpy as np
import pytest
import synthetic_runs as syn

from repro.compare import CompareError, compare_figure, read_digitized
from repro.figures.results import figure_curves


def write_csv(path, x, y, header="t_s,value_mm", tags=None):
    lines = [f"# {k}: {v}" for k, v in (tags or {}).items()]
    if header:
        lines.append(header)
    lines += [f"{a:.9g},{b:.9g}" for a, b in zip(x, y, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def runs():
    # the NN run's sensor 2: 0.3 mm at 2.5 Hz, decaying at 4 /s after the motion ends at 2.6 s
    return syn.figure_runs(8)


def test_a_copy_of_the_reproduced_curve_scores_perfectly(tmp_path, runs):
    c = {k.key: k for k in figure_curves(8, runs)}["a/nn"]
    path = write_csv(tmp_path / "copy.csv", c.x, c.y, tags={"panel": "a", "line": "nn"})
    s = compare_figure(8, [path], runs, out_dir=None).scores[0]
    assert (s.panel, s.line, s.points) == ("a", "nn", len(c.x))
    assert s.rms_mm == pytest.approx(0.0, abs=1e-6)
    assert s.shift_s == pytest.approx(0.0, abs=1e-9)
    assert s.amplitude_ratio == pytest.approx(1.0, rel=1e-6)
    assert s.freq_digitized_hz == pytest.approx(s.freq_reproduced_hz, rel=1e-6)
    assert s.freq_reproduced_hz == pytest.approx(2.5, abs=0.05)
    assert s.decay_reproduced_1_s == pytest.approx(4.0, rel=0.1)


def test_a_shifted_scaled_resampled_curve_is_recovered(tmp_path, runs):
    """The "published" curve: the known one 1.5 times larger, 0.1 s later, decaying at 2 /s
    instead of 4 /s, digitized at 40 uneven points per second."""
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0.2, 7.8, 300))
    t_src = t - 0.1
    env = np.where(t_src <= 2.6, 1.0, np.exp(-2.0 * (t_src - 2.6)))
    y = 1.5 * 0.3 * env * np.sin(2 * math.pi * 2.5 * t_src)  # mm, relative to t = 0
    path = write_csv(tmp_path / "fig8_a_nn.csv", t, y)  # panel and line from the name
    result = compare_figure(8, [path], runs, out_dir=tmp_path / "out")
    s = result.scores[0]
    assert (s.panel, s.line) == ("a", "nn")
    assert s.shift_s == pytest.approx(-0.1, abs=2 / 256)
    assert s.amplitude_ratio == pytest.approx(1.5, rel=0.05)
    assert s.freq_digitized_hz == pytest.approx(2.5, abs=0.05)
    assert s.decay_digitized_1_s == pytest.approx(2.0, rel=0.15)
    assert s.decay_reproduced_1_s == pytest.approx(4.0, rel=0.1)
    assert s.rms_mm > 0.01
    assert [p.name for p in result.paths] == ["compare_fig8.png", "compare_fig8.svg"]
    assert all(p.stat().st_size > 1000 for p in result.paths)


def test_fig10_path_distance(tmp_path):
    runs = syn.figure_runs(10)
    desired = {c.key: c for c in figure_curves(10, runs)}["b/desired"]
    # the desired circle scaled by 1 mm about its centre: 1 mm from it everywhere
    cx, cz = syn.CIRCLE_CENTRE
    phi = np.linspace(0, 2 * math.pi, 90)
    r = syn.CIRCLE_RADIUS + 1e-3
    path = write_csv(tmp_path / "d.csv", cx + r * np.cos(phi), cz + r * np.sin(phi),
                     header=None, tags={"panel": "b", "line": "desired"})
    s = compare_figure(10, [path], runs, out_dir=None).scores[0]
    # + up to 0.1 mm: the reproduced path's chords between 64 Hz samples cut inside the circle
    assert s.rms_mm == pytest.approx(1.0, abs=0.05)
    assert s.amplitude_ratio == pytest.approx(r / syn.CIRCLE_RADIUS, rel=1e-3)
    assert math.isnan(s.freq_digitized_hz) and math.isnan(s.shift_s)
    assert len(desired.x) > 10


@pytest.mark.parametrize("content, name, message", [
    ("x,y\n0,1\n1,2\n", "fig8_a_nn.csv", "header 'x,y' is not 't_s,value_mm'"),
    ("t_s,value_mm\n0,1\n", "fig8_a_nn.csv", "fewer than 2 data rows"),
    ("t_s,value_mm\n0,1\n1,oops\n", "fig8_a_nn.csv", "non-numeric"),
    ("t_s,value_mm\n0,1\n1,2\n", "curve.csv", "no '# panel:'"),
    ("# panel: c\n# line: nn\nt_s,value_mm\n0,1\n1,2\n", "x.csv", "panel 'c'"),
])
def test_bad_csv_is_one_line(tmp_path, content, name, message):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(CompareError, match=message) as e:
        read_digitized(path, 8)
    assert "\n" not in str(e.value)


def test_unknown_line_or_file(tmp_path, runs):
    path = write_csv(tmp_path / "fig8_b_pd.csv", [0, 1, 2], [0, 1, 0])
    with pytest.raises(CompareError, match="no line 'pd' in panel 'b'.*kd0, nn"):
        compare_figure(8, [path], runs, out_dir=None)
    with pytest.raises(CompareError, match="file not found"):
        compare_figure(8, [tmp_path / "none.csv"], runs, out_dir=None)
    with pytest.raises(CompareError, match="no digitized CSV"):
        compare_figure(8, [], runs, out_dir=None)
