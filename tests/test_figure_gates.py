"""The CI figure-diff gates (repro.figure_gates) on freshly simulated runs of Fig. 7-10.

The first two tests are the gates themselves: the regenerated curves and the text-free images
must match the committed references (``data/reference``, ``figures/baseline``; regenerate them
on purpose with ``make update-baselines``). The others show that each gate fails on a perturbed
curve and passes what it should tolerate.
"""

from __future__ import annotations

import numpy as np
import pytest

from repro import figure_gates as gates
from repro.figures.results import FIGURES, figure_curves


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every run of Fig. 7-10, simulated now (a few seconds)."""
    from repro.runs.store import RunStore

    return gates.regenerate_runs(RunStore(tmp_path_factory.mktemp("gate-runs")))


def perturbed(runs_of_figure, label, column, change):
    """A copy of a figure's runs with ``column`` of run ``label`` replaced by change(values)."""
    out = dict(runs_of_figure)
    r = out[label]
    frame = r.to_pandas().copy()
    frame[column] = change(frame[column].to_numpy())
    out[label] = r.replaced(frame=frame)
    return out


@pytest.mark.parametrize("n", FIGURES)
def test_curves_match_the_committed_reference(runs, n):
    result = gates.check_curves(n, runs[n])
    assert result.passed, result.summary()


@pytest.mark.parametrize("n", FIGURES)
def test_images_match_the_committed_baseline(runs, n):
    # on failure the images go to $REPRO_ARTIFACTS (CI can collect them), named in the message
    result = gates.check_image(n, runs[n])
    assert result.passed, result.summary()
    assert not result.artifacts  # nothing saved when passing


def test_references_are_small():
    sizes = [p.stat().st_size for p in gates.REFERENCE_DIR.glob("fig*.csv")]
    sizes += [p.stat().st_size for p in gates.BASELINE_DIR.glob("fig*.png")]
    assert len(sizes) == 8
    assert sum(sizes) < 800_000


def test_curve_gate_fails_on_a_perturbed_curve(runs):
    # 5 % more amplitude on one sensor of one run: within atol pointwise, caught by the RMS
    def amplify(x):
        return x[0] + 1.05 * (x - x[0])

    result = gates.check_curves(7, perturbed(runs[7], "kdp8", "m2", amplify))
    assert not result.passed
    assert any(m.startswith("a/kdp8: RMS difference") for m in result.messages), result.messages
    assert all(m.startswith("a/kdp8") for m in result.messages)
    # one sample off by 0.1 mm (4 LSB): caught pointwise
    def bump(x):
        y = x.copy()
        y[100] += 1e-4
        return y

    result = gates.check_curves(8, perturbed(runs[8], "nn", "m3", bump))
    assert any(m.startswith("b/nn: 1 of") and "beyond atol" in m for m in result.messages)
    # Fig. 10: the NN's end point 0.1 mm further out in z after t = 1 s
    def lift(z):
        return z + np.where(np.arange(len(z)) > 64, 1e-4, 0.0)

    result = gates.check_curves(10, perturbed(runs[10], "nn", "z_ee", lift))
    assert not result.passed and any(m.startswith("a/nn") for m in result.messages)


def test_curve_gate_tolerates_one_quantisation_flip(runs):
    def flip(x):
        y = x.copy()
        y[200] += 2.0 * 0.05 / 2**12  # one LSB of the 12-bit +-50 mm channel
        return y

    result = gates.check_curves(9, perturbed(runs[9], "nn", "m2", flip))
    assert result.passed, result.summary()


def test_curve_gate_fails_on_a_shorter_run_or_another_status(runs):
    r = dict(runs[8])
    short = dict(r)
    short["nn"] = r["nn"].replaced(frame=r["nn"].to_pandas().iloc[:200],
                                      status="unstable", reason="test")
    result = gates.check_curves(8, short)
    assert any("status 'unstable', reference 'ok'" in m for m in result.messages)
    assert any("200 samples, reference" in m for m in result.messages)


def test_image_gate_fails_on_a_perturbed_curve_and_saves_the_diff(runs, tmp_path):
    def amplify(x):
        return x[0] + 1.05 * (x - x[0])

    result = gates.check_image(7, perturbed(runs[7], "kdp8", "m2", amplify), artifacts=tmp_path)
    assert not result.passed
    assert "RMS pixel difference" in result.messages[0]
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["fig7-actual.png", "fig7-diff.png", "fig7-expected.png"]
    diff = gates._pixels((tmp_path / "fig7-diff.png").read_bytes())
    assert diff.min() < 255 and diff.max() == 255  # some pixels differ, the rest are white


def test_image_rms_of_identical_and_different_sizes(runs):
    png = gates.render_gate_png(9, runs[9])
    assert png == gates.render_gate_png(9, runs[9])  # the same bytes each time
    assert gates.image_rms(png, png) == 0.0
    assert gates.image_rms(png, gates.render_gate_png(10, runs[10])) > 0
    assert b"Software" not in png


def test_update_baselines_writes_what_check_then_passes(runs, tmp_path):
    ref, base = tmp_path / "ref", tmp_path / "base"
    paths = gates.update_baselines(reference_dir=ref, baseline_dir=base, runs=runs)
    assert sorted(p.name for p in paths) == sorted(
        [f"fig{n}.csv" for n in FIGURES] + [f"fig{n}.png" for n in FIGURES])
    results = gates.check_all(reference_dir=ref, baseline_dir=base, artifacts=tmp_path / "a",
                              runs=runs)
    assert all(r.passed for r in results), [r.summary() for r in results]
    # the reference holds exactly the plotted curves
    reference, statuses = gates.read_reference(ref / "fig10.csv")
    curves = {c.key: c for c in figure_curves(10, runs[10])}
    assert set(reference) == set(curves) and set(statuses) == set(curves)
    np.testing.assert_allclose(reference["c/nn"][1], curves["c/nn"].y, rtol=1e-11)
    # and a missing reference is a failure, not a pass
    missing = gates.check_curves(7, runs[7], tmp_path / "nowhere")
    assert not missing.passed and "make update-baselines" in missing.messages[0]


def test_command_line_usage():
    assert gates.main(["bogus"]) == 2
