"""The sensor-placement study of section IV.A and its command."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.model.params import BASE_FILE, load_params
from repro.model.sensors import Layout, condition_number
from repro.studies.placement import monte_carlo, optimise_in_disk, optimise_on_arms, predicted_rms


def paper_cond(a: float) -> float:
    """cond(A) of the paper's form with Sz1 = Sx2 = a, by hand: A^T A has the eigenvalue a^2
    (direction alpha - beta) and those of [[a^2, -sqrt2 a], [-sqrt2 a, 3]]."""
    tr, det = a * a + 3.0, a * a
    hi = (tr + math.sqrt(tr * tr - 4 * det)) / 2
    lo = det / hi  # not (tr - sqrt(...))/2, which cancels for large a
    eig = [a * a, lo, hi]
    return math.sqrt(max(eig) / min(eig))


def t_layout_cond(a: float) -> float:
    """Optimum on the full arms, by hand: the (beta, gamma) block [[v^2, -v], [-v, 3]] of A^T A
    bounds cond(A) below (interlacing); its ratio r obeys r + 1/r = (v^2 + 3)^2 / (2 v^2) - 2,
    least at v = min(a, sqrt 3); a pair at +-u on the other arm attains it."""
    v = min(a, math.sqrt(3.0))
    k = (v * v + 3) ** 2 / (2 * v * v) - 2
    return math.sqrt((k + math.sqrt(k * k - 4)) / 2)


@pytest.mark.parametrize("radius, cond, ring", [(0.6, math.sqrt(2) / 0.6, 0.6),
                                                (2.0, 1.0, math.sqrt(2))])
def test_disk_optimum_is_the_equilateral_triangle(radius, cond, ring):
    layout, c = optimise_in_disk(radius, seed=1)
    assert c == pytest.approx(cond, rel=1e-7)
    p = layout.rest_positions()
    assert np.allclose(np.hypot(p[:, 0], p[:, 1]), ring, rtol=1e-5)
    sides = [np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (1, 2), (0, 2))]
    assert np.allclose(sides, ring * math.sqrt(3), rtol=1e-5)


def test_no_random_layout_in_the_disk_beats_sqrt2_over_r():
    # The hand bound cond(A) >= sqrt(2)/R (R <= sqrt 2) used above, checked by sampling.
    rng = np.random.default_rng(0)
    r, phi = 0.6 * np.sqrt(rng.uniform(0, 1, (5000, 3))), rng.uniform(0, 2 * np.pi, (5000, 3))
    conds = [condition_number(Layout(r[k] * np.sin(phi[k]), r[k] * np.cos(phi[k])))
             for k in range(5000)]
    assert min(conds) >= math.sqrt(2) / 0.6 * (1 - 1e-12)


@pytest.mark.parametrize("scale", [1.0, 1000.0])
def test_full_arms_optimum_is_the_t_layout(scale):
    layout, c = optimise_on_arms(0.6, both_sides=True, length_scale=scale)
    assert c == pytest.approx(t_layout_cond(0.6 * scale), rel=1e-8)
    assert layout.sz[0] == pytest.approx(-layout.sz[2])  # the pair is centred
    assert layout.sx[1] == pytest.approx(min(0.6, math.sqrt(3) / scale))


def test_half_arms_give_the_papers_form_and_its_unit_dependence():
    layout, c = optimise_on_arms(0.6, both_sides=False)
    assert layout.is_paper_form()
    assert np.allclose([layout.sz[0], layout.sx[1]], 0.6)
    assert c == pytest.approx(paper_cond(0.6), rel=1e-12)
    # in mm the same constraint moves the sensors to sqrt(3) mm from the centre
    layout_mm, c_mm = optimise_on_arms(0.6, both_sides=False, length_scale=1000.0)
    assert layout_mm.is_paper_form()
    assert np.allclose([layout_mm.sz[0], layout_mm.sx[1]], math.sqrt(3) * 1e-3, rtol=1e-5)
    assert c_mm == pytest.approx(paper_cond(math.sqrt(3)), rel=1e-8)


def test_cond_depends_on_the_units():
    paper = Layout.paper(0.6, 0.6)
    assert condition_number(paper) == pytest.approx(paper_cond(0.6), rel=1e-12)
    assert condition_number(paper, 1000.0) == pytest.approx(paper_cond(600.0), rel=1e-12)
    assert condition_number(paper, angle_scale=180 / math.pi) == pytest.approx(
        paper_cond(0.6 * math.pi / 180), rel=1e-12)


def test_monte_carlo_matches_the_linear_theory_and_is_seeded():
    config = load_params().sensors
    paper = Layout.paper(0.6, 0.6)
    err = monte_carlo(paper, config, 20_000, seed=4)
    assert err.estimator == "eq12"
    assert np.allclose(err.exact, predicted_rms(paper, config), rtol=0.03)
    assert np.allclose(err.linear, err.exact, rtol=0.01)
    again = monte_carlo(paper, config, 20_000, seed=4)
    assert np.array_equal(err.exact, again.exact)
    general = monte_carlo(Layout([0.1, 0.45, -0.3], [0.55, -0.2, -0.35]), config, 2000, seed=4)
    assert general.estimator == "newton"


def test_placement_command_writes_table_summary_and_figure(tmp_path):
    r = CliRunner().invoke(main, ["placement", "--samples", "300", "--seed", "7",
                                  "--data-dir", str(tmp_path / "data"),
                                  "--fig-dir", str(tmp_path / "figures")])
    assert r.exit_code == 0, r.output
    assert "paper" in r.output and "half-arms, lengths in m" in r.output
    table = pd.read_csv(tmp_path / "data" / "placement.csv")
    assert (tmp_path / "data" / "placement.txt").read_text().strip()
    png = tmp_path / "figures" / "placement.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = table.set_index("layout")
    assert rows.loc["paper", "cond_m"] == pytest.approx(paper_cond(0.6), rel=1e-9)
    assert rows.loc["half-arms (m)", "cond_m"] == pytest.approx(rows.loc["paper", "cond_m"])
    assert rows.loc["arms (m)", "cond_m"] < rows.loc["paper", "cond_m"]
    assert rows.loc["disk (m)", "cond_m"] == pytest.approx(math.sqrt(2) / 0.6, rel=1e-7)
    assert rows.loc["disk (mm)", "cond_mm"] == pytest.approx(1.0, rel=1e-7)
    assert (table["samples"] == 300).all() and (table["seed"] == 7).all()
    verdict = next(line for line in r.output.splitlines()
                   if line.startswith("half-arms, lengths in m"))
    assert ": optimal;" in verdict
    verdict = next(line for line in r.output.splitlines() if line.startswith("arms, lengths in m"))
    assert "not optimal" in verdict


def test_placement_command_rejects_a_collinear_layout(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(f'inherits = "{BASE_FILE}"\n[sensors]\nsx = [0.0, 0.0, 0.0]\n')
    r = CliRunner().invoke(main, ["placement", "--params", str(f), "--data-dir",
                                  str(tmp_path / "data"), "--fig-dir", str(tmp_path)])
    assert r.exit_code == 2
    assert "collinear" in r.output and "Traceback" not in r.output
