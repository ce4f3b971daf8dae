"""tools/compare_runs.py (issue 25): two dumps of the same runs compare as identical to the bit,
and a one-ulp change, a signed zero, a changed status or a missing run do not."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "tools" / "compare_runs.py"
_spec = importlib.util.spec_from_file_location("compare_runs", _PATH)
compare_runs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compare_runs)


def _dump(path: Path, runs: dict[str, tuple[str, dict[str, np.ndarray]]]) -> Path:
    arrays = {f"{name}|{col}": v for name, (_, cols) in runs.items() for col, v in cols.items()}
    meta = {name: {"status": status, "reason": "", "columns": sorted(cols)}
            for name, (status, cols) in runs.items()}
    np.savez(path, __meta__=np.array(json.dumps(meta)), **arrays)
    return path


def _runs(theta: np.ndarray, status: str = "ok") -> dict[str, tuple[str, dict[str, np.ndarray]]]:
    return {"fig8/nn": (status, {"t": np.arange(4) / 64.0, "theta1": theta}),
            "variant/rigid": ("ok", {"t": np.arange(4) / 64.0, "theta1": np.ones(4)})}


THETA = np.array([0.0, 0.1, 0.2, 0.3])


def test_identical_dumps_compare_equal(tmp_path, capsys):
    old = _dump(tmp_path / "old.npz", _runs(THETA))
    new = _dump(tmp_path / "new.npz", _runs(THETA.copy()))
    assert compare_runs.compare(str(old), str(new)) == 0
    assert "all identical to the bit" in capsys.readouterr().out


@pytest.mark.parametrize("change", ["ulp", "signed zero", "status", "missing run"])
def test_any_difference_is_reported(tmp_path, capsys, change):
    theta, status, runs = THETA.copy(), "ok", None
    if change == "ulp":
        theta[2] = np.nextafter(theta[2], 1.0)
    elif change == "signed zero":
        theta[0] = -0.0
    elif change == "status":
        status = "unstable"
    runs = _runs(theta, status)
    if change == "missing run":
        del runs["variant/rigid"]
    old = _dump(tmp_path / "old.npz", _runs(THETA))
    new = _dump(tmp_path / "new.npz", runs)
    assert compare_runs.compare(str(old), str(new)) == 1
    out = capsys.readouterr().out
    assert "1 differ" in out
    if change == "ulp":
        assert "theta1" in out and "2.78e-17" in out


def test_dump_overrides_reach_every_config():
    """--param (e.g. nn.kernel=numpy, the NN's numpy path) sets the parameter in every run."""
    configs = compare_runs._configs(0.1, {"nn.kernel": "numpy"})
    assert len(configs) > 20
    # in every run that reads it (only an NN run's config holds the NN's group)
    held = [c["params"]["nn"]["kernel"] for c in configs.values() if "nn" in c["params"]]
    assert len(held) > 10 and set(held) == {"numpy"}
    variant = configs["variant/nn-linear"]["params"]
    assert variant["sensors"]["estimator"] == "linear"  # the variant's own change stays
