"""What the figures say: the NN's seed and the seeds' spread in Figs. 8-10, Fig. 10's legends
clear of the paths, the sign identification's title and legend, the sweep's dashed limit, and
the animation's panels named by what the runs are (not by their keys)."""

from __future__ import annotations

import dataclasses

import numpy as np
import synthetic_runs as syn
from matplotlib.collections import PolyCollection

from repro.analysis.scene import run_title
from repro.figures import fig8, fig10
from repro.figures.style import style
from repro.runs.store import StoredRun


def _with_seed(run: StoredRun, seed: int) -> StoredRun:
    config = dict(run.config)
    config["params"] = {**config.get("params", {}), "nn": {"seed": seed}}
    return StoredRun(None, {**run.metadata, "config": config}, run.to_pandas())


def _seeded_fig8(n: int = 4) -> dict[str, StoredRun]:
    runs = syn.figure_runs(8)
    runs["nn"] = _with_seed(runs["nn"], 7)
    for k in range(1, n):
        r = syn.run(f"nn.s{k}", damper="nn", decay=4.0, amp=3e-4 * (1 + 0.1 * k))
        runs[f"nn.s{k}"] = _with_seed(r, 7 + k)
    return runs


def test_fig8_names_its_seed_and_shows_the_seeds_band():
    runs = _seeded_fig8()
    keys = {c.key for c in fig8.curves(runs)}
    assert {"a/nn.p10", "a/nn.p90", "b/nn.p10", "b/nn.p90"} <= keys
    with style():
        fig = fig8.plot(runs)
        ax = fig.get_axes()[0]
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "neural network, seed 7 (1 of 4)" in labels
        assert "neural network: p10-p90 of the 4 seeds" in labels
        assert any(isinstance(c, PolyCollection) for c in ax.collections)
    # one seed only (as the CI gates regenerate them): no band, no seed named
    single = syn.figure_runs(8)
    assert not any(c.line.endswith((".p10", ".p90")) for c in fig8.curves(single))


def test_fig10_legends_sit_inside_the_contour_clear_of_the_paths():
    runs = syn.figure_runs(10)
    with style():
        fig = fig10.plot(runs)
        fig.canvas.draw()
        for ax in fig.get_axes()[:2]:
            box = ax.get_legend().get_window_extent()
            for line in ax.get_lines():
                xy = ax.transData.transform(np.column_stack(line.get_data()))
                inside = ((xy[:, 0] > box.x0) & (xy[:, 0] < box.x1)
                          & (xy[:, 1] > box.y0) & (xy[:, 1] < box.y1))
                assert not inside.any(), (ax.get_title(), line.get_label())


def test_sign_identification_has_a_title_and_a_legend(tmp_path, monkeypatch):
    import matplotlib.figure

    from repro.figures import signs
    from repro.identify.signs import SignIdentification

    seen = {}
    original = matplotlib.figure.Figure.savefig

    def spy(self, *args, **kwargs):
        seen["title"] = self._suptitle.get_text() if self._suptitle else ""
        seen["legend"] = [t.get_text() for lg in self.legends for t in lg.get_texts()]
        return original(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    t = np.linspace(0.0, 1.5, 97)
    ident = SignIdentification.__new__(SignIdentification)
    for name, value in {"t": t, "delta": np.zeros((6, len(t), 6)) + 1e-4,
                        "matrix": np.ones((6, 6)), "pulse_torque": np.ones(6),
                        "pulse_time": 0.0625, "read_time": 0.015625}.items():
        object.__setattr__(ident, name, value)
    signs.plot_sign_identification(ident, tmp_path / "s.png")
    assert seen["title"].startswith("Sign identification (eq. 14)")
    assert any(x.startswith("pulse, 0-62.5 ms") for x in seen["legend"])
    assert any(x.startswith("read instant, t = 15.6 ms") for x in seen["legend"])


def test_the_animation_names_runs_by_what_they_are():
    assert run_title(syn.config("x", "pd", 8.0, 0.0)) == "PD damper, K_dp = 8, K_dv = 0, T1-fast"
    assert run_title(syn.config("x", "none")) == "rigid-body control only, T1-fast"
    assert run_title(syn.config("x", "pd")) == "inverse dynamics alone (K_dp = K_dv = 0), T1-fast"
    nn = syn.config("x", "nn")
    nn["params"]["nn"] = {"seed": 7}
    assert run_title(nn) == "NN damper (seed 7), T1-fast"
    lqr = syn.config("x", "lqr", trajectory="T2")
    lqr["params"]["lqr"] = {"rho": 100.0}
    assert run_title(lqr) == "LQR damper (rho = 100), T2"
    assert run_title(syn.config("x", "my_damper.py:MyDamper")) == "damper MyDamper, T1-fast"


def test_the_sweeps_dashed_limit_is_drawn(tmp_path):
    from test_report_studies import write_fake_sweep

    from repro.figures.sweep_maps import plot_sweep
    from repro.studies.sweep import read_sweep_tables

    write_fake_sweep(tmp_path)
    for r in read_sweep_tables(tmp_path).values():
        # as in the shipped sweep: every stable point's error below the limit
        r = dataclasses.replace(r, tracking_tolerance=100.0)
        assert r.tracking_limit > np.nanmax(r.table.joint_error_rad)
        with style():
            fig = plot_sweep(r)
            dashed = [ln for ax in fig.get_axes() for ln in ax.get_lines()
                      if ln.get_linestyle() == "--"
                      and np.allclose(ln.get_ydata(), r.tracking_limit * 1e3)]
            assert dashed, "the best-PD limit's dashed line is missing"
