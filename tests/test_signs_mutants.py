"""The sign identification of eq. 14 one function at a time (issue 35 item 2,
:mod:`repro.identify.signs`): the sign rules at their exact thresholds, the pulse runs and the
quasi-static equilibria against an independent re-run of the same simulation, a reversed pulse
(the response per N m keeps its signs), the saturation check at its tie, the identification's
key and its inputs, the sign-file cache and every way a sign file is refused.

One identification of the shipped parameters takes ~0.3 s (six 1.5 s pulse runs and seven
equilibria), so the tests run it rather than stubbing it, except where a stub is the point (a
failed run, counting identifications)."""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from repro.control.computed_torque import ComputedTorque
from repro.control.nn_damper import DAMPED_JOINTS
from repro.identify import signs as sg
from repro.identify.signs import (
    SIGNALS,
    SignMatrices,
    compare_with_paper,
    identification_inputs,
    identification_key,
    identify_signs,
    read_sign_file,
)
from repro.loop.simulate import closed_loop_equilibrium, simulate
from repro.loop.trajectories import Hold
from repro.model.params import ParamsError, identification_pulses, load_params
from repro.model.plant import N_BASE, ExudynPlant
from repro.provenance import SIMULATION_PACKAGES, code_version


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture()
def ident(params):
    """Per test (0.3 s), not per module: mutmut maps a test to the functions it reaches, and a
    module fixture is reached only by the first test that sets it up."""
    return identify_signs(params)


# ---------------------------------------------------------------------------------------------
# The sign rules


def test_signs_zero_a_response_at_or_below_1e_6_of_its_rows_largest():
    """Row 1: largest 2, threshold 1e-6 * 2 = 2e-6 (exact in binary: a power-of-two multiple):
    -2e-6 is at it (sign 0, ``<=``), -3e-6 above (-1). Row 2 is scaled by its own largest,
    1e-9: threshold 1e-15, so 5e-16 is 0 and -2e-15 is -1 (a threshold of any other row, or an
    absolute 1e-6, would zero it). An all-zero row is all 0 (the 1e-300 floor keeps the
    threshold finite), and a row below 1e-300 is read against 1e-306."""
    assert 1e-6 * 2.0 == 2e-6
    values = np.array([[2.0, -2e-6, -3e-6, 0.0],
                       [1e-9, 5e-16, -2e-15, 0.0],
                       [0.0, 0.0, 0.0, 0.0],
                       [1e-303, 5e-307, -2e-306, 0.0]])
    expected = np.array([[1, 0, -1, 0], [1, 0, -1, 0], [0, 0, 0, 0], [1, 0, -1, 0]], float)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = sg._signs(values)
    assert np.array_equal(got, expected)
    assert np.array_equal(sg._signs(-values), -expected)   # a reversed response, reversed signs


def test_signs_read_the_last_axis_of_a_stack():
    """A (2, 1, 3) stack: each (1, 3) row is scaled alone (axis -1, kept for broadcasting)."""
    values = np.array([[[4.0, 3e-6, -5e-6]], [[1e-3, 5e-10, -2e-9]]])  # thresholds 4e-6, 1e-9
    assert np.array_equal(sg._signs(values), np.array([[[1, 0, -1]], [[1, 0, -1]]], float))


def test_quasi_static_signs_zero_below_1e_2_of_the_largest_of_all():
    """Largest |static| 4 (any joint): threshold 0.04 (= 4 * 0.01 exactly). 0.04 is at it and
    keeps its sign (``<``); 0.03 and -0.0399 are 0, though 0.03 is its own row's largest."""
    assert 1e-2 * 4.0 == 0.04
    static = np.array([[0.0, -4.0, 2.0],
                       [0.04, -0.04, 0.05],
                       [0.03, -0.0399, 0.0]])
    expected = np.array([[0, -1, 1], [1, -1, 1], [0, 0, 0]], float)
    assert np.array_equal(sg._quasi_static_signs(static), expected)
    assert np.array_equal(sg._quasi_static_signs(-static), -expected)


# ---------------------------------------------------------------------------------------------
# The pulse runs


def _pulse_run(params, j: int, torque: float):
    """Joint j's pulse run, rebuilt here: the true state read, the rest pose held, ``torque``
    N m on joint j for t < damper.identify_pulse_time, nothing after."""
    true_state = params.replace(**{"sensors.estimator": "true"})
    pulse_time = params.damper.identify_pulse_time

    def disturbance(t: float) -> np.ndarray:
        u = np.zeros(6)
        u[j] = torque if t < pulse_time - 1e-9 else 0.0  # samples are 1/64 s apart
        return u

    return simulate(true_state, Hold(np.array(params.arm.rest_pose)),
                    params.damper.identify_window, plant=ExudynPlant(true_state),
                    disturbance=disturbance)


def test_each_joints_response_is_its_own_pulse_run_read_one_sample_after_the_start(params,
                                                                                  ident):
    """The record of joint j is the run above minus its first sample; the response is that
    record (deflections, then their rates) at the read time, 0.015625 s = 1 sample of 1/64 s,
    per N m of pulse."""
    pulses = identification_pulses(params)
    assert np.array_equal(ident.pulse_torque, pulses)
    assert ident.pulse_time == params.damper.identify_pulse_time == 0.0625
    assert ident.read_time == 1.0 / 64.0
    assert ident.delta.shape == (6, ident.t.size, 3) == ident.delta_dot.shape
    k = 1
    assert ident.t[k] == ident.read_time
    for j in range(6):
        r = _pulse_run(params, j, pulses[j])
        assert np.allclose(ident.t, r.t, rtol=0, atol=1e-12)
        assert np.allclose(ident.delta[j], r.delta - r.delta[0], rtol=1e-9, atol=1e-15)
        assert np.allclose(ident.delta_dot[j], r.delta_dot, rtol=1e-9, atol=1e-15)
        expected = np.concatenate([r.delta[k] - r.delta[0], r.delta_dot[k]]) / pulses[j]
        assert np.allclose(ident.response[j], expected, rtol=1e-9, atol=1e-18)
        assert np.all(ident.delta[j, 0] == 0)


def test_the_sign_matrix_is_each_halfs_signs_and_used_keeps_joints_2_and_3(ident):
    """Deflections (columns 1-3) and rates (4-6) are read as two rows each, every joint;
    ``used`` keeps rows 2 and 3 (section V) and zeroes the others."""
    r = ident.response
    assert np.array_equal(ident.matrix,
                          np.concatenate([sg._signs(r[:, :3]), sg._signs(r[:, 3:])], axis=1))
    assert np.all(np.abs(ident.matrix[list(DAMPED_JOINTS)]) == 1)   # every entry responds
    for j in range(6):
        want = ident.matrix[j] if j in DAMPED_JOINTS else np.zeros(6)
        assert np.array_equal(ident.used[j], want)


class _Plus:
    """A controller plus ``torque`` N m on ``joint`` (written apart from signs.py's)."""

    def __init__(self, inner: ComputedTorque, joint: int, torque: float) -> None:
        self.inner, self.joint, self.torque = inner, joint, torque

    def reset(self) -> None:
        self.inner.reset()

    def step(self, measurement, reference):  # noqa: ANN001, ANN201 - a Controller's step
        u = np.array(self.inner.step(measurement, reference), dtype=float)
        u[self.joint] += self.torque
        return u


def test_the_quasi_static_response_is_the_equilibriums_shift_per_N_m(params, ident):
    """Per joint: (platform coordinates at the equilibrium with the pulse's torque held on
    that joint - those without) / torque, and its signs under the 1e-2 rule."""
    pulses = identification_pulses(params)
    plant = ExudynPlant(params.replace(**{"sensors.estimator": "true"}))
    ct = ComputedTorque.from_params(params)
    ref = Hold(np.array(params.arm.rest_pose))(0.0)
    rest = closed_loop_equilibrium(plant.tree, ct, ref)
    for j in range(6):
        q = closed_loop_equilibrium(plant.tree, _Plus(ct, j, pulses[j]), ref)
        assert np.allclose(ident.quasi_static_response[j], (q[:N_BASE] - rest[:N_BASE])
                           / pulses[j], rtol=1e-9, atol=1e-20)
    assert np.array_equal(ident.quasi_static,
                          sg._quasi_static_signs(ident.quasi_static_response))
    assert ident.quasi_static.shape == (6, 3)


def test_the_extra_torque_goes_on_its_joint_only_and_leaves_the_inner_output_alone():
    """``_WithExtraTorque``: 2.5 N m more on joint 3 (index 2) of the inner controller's
    torque, whose own array is not changed; reset reaches the inner controller."""
    class Inner:
        def __init__(self) -> None:
            self.out, self.resets = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), 0

        def step(self, measurement, reference):  # noqa: ANN001, ANN202, ARG002
            return self.out

        def reset(self) -> None:
            self.resets += 1

    inner = Inner()
    c = sg._WithExtraTorque(inner, 2, 2.5)
    assert np.array_equal(c.step(None, None), [1.0, 2.0, 5.5, 4.0, 5.0, 6.0])
    assert np.array_equal(inner.out, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    c.reset()
    assert inner.resets == 1


def test_a_reversed_pulse_reverses_the_records_and_keeps_the_signs_per_N_m(params, ident):
    """The response is linear in the small pulse (about 8 mrad of joint motion): pushing each
    joint the other way (pulse_scale -1) reverses its records and leaves the response per N m,
    so the signs, the same to 1 % of each row's largest. (Not the quasi-static signs: joint
    2's beta shift per N m, 1.8 % of the largest pushed one way, 0.75 % the other: second
    order, it falls below the 1 % rule.)"""
    back = identify_signs(params, pulse_scale=-1.0)
    assert np.array_equal(back.pulse_torque, -ident.pulse_torque)
    for j in range(6):
        scale = np.max(np.abs(ident.delta[j]))
        assert np.allclose(back.delta[j], -ident.delta[j], rtol=0, atol=1e-2 * scale)
        for half in (slice(0, 3), slice(3, 6)):
            row = ident.response[j, half]
            assert np.allclose(back.response[j, half], row, rtol=0,
                               atol=1e-2 * np.max(np.abs(row)))
    assert np.array_equal(back.matrix, ident.matrix)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_pulse_at_the_torque_limit_is_allowed_and_one_beyond_it_refused(params, monkeypatch,
                                                                          sign):
    """With arm.torque_limit set to the pulses themselves, scale 1 is at the limit on every
    joint and passes the check (it reaches the first pulse run, stubbed here: the servo's own
    torque on top would saturate); scale 1.5 exceeds it on all, named for joint 1. The limit
    bounds the pulse's size, either way: a reversed pulse (scale -1, -1.5) is judged alike,
    named with its negative torque."""
    pulses = identification_pulses(params)
    at_limit = params.replace(**{"arm.torque_limit": pulses.tolist()})

    def reached(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise LookupError("the pulse run was reached")

    monkeypatch.setattr(sg, "simulate", reached)
    with pytest.raises(LookupError, match="reached"):
        identify_signs(at_limit, pulse_scale=sign)
    with pytest.raises(ParamsError) as e:
        identify_signs(at_limit, pulse_scale=1.5 * sign)
    assert str(e.value) == (f"pulse_scale = {1.5 * sign:g}: the pulse on joint 1 would be "
                            f"{1.5 * sign * pulses[0]:.4g} N m, beyond its torque limit "
                            f"arm.torque_limit = {pulses[0]:g} N m")


def test_a_zero_pulse_is_refused_before_any_run(params) -> None:
    """Scale 0 pulses nothing: refused before any run (its responses per N m would be
    0 / 0)."""
    with pytest.raises(ParamsError, match=r"^pulse_scale = 0: a zero pulse identifies nothing$"):
        identify_signs(params, pulse_scale=0.0)


def test_the_first_saturated_joint_is_named_and_a_nan_scale_is_saturated(params):
    """Limits twice the pulses but joint 2's (index 1) and joint 5's at their pulses: at scale
    1.5 those two saturate and the first, joint 2, is named. A NaN scale makes every pulse NaN,
    refused as joint 1's (``~(pulse <= limit)`` holds for NaN)."""
    pulses = identification_pulses(params)
    limits = 2.0 * pulses
    limits[[1, 4]] = pulses[[1, 4]]
    low = params.replace(**{"arm.torque_limit": limits.tolist()})
    with pytest.raises(ParamsError) as e:
        identify_signs(low, pulse_scale=1.5)
    assert str(e.value) == (f"pulse_scale = 1.5: the pulse on joint 2 would be "
                            f"{1.5 * pulses[1]:.4g} N m, beyond its torque limit "
                            f"arm.torque_limit = {pulses[1]:g} N m")
    with pytest.raises(ParamsError, match=r"^pulse_scale = nan: the pulse on joint 1 would be nan"):
        identify_signs(params, pulse_scale=float("nan"))


def test_a_failed_pulse_run_is_an_error_naming_the_joint(params, monkeypatch):
    """A pulse run that does not end "ok" identifies nothing: the error names the joint and
    the run's reason."""
    class Failed:
        status, reason = "unstable", "deflection beyond 1 rad"

    calls = []

    def fake(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        calls.append(kwargs["disturbance"])
        return Failed()

    monkeypatch.setattr(sg, "simulate", fake)
    with pytest.raises(RuntimeError) as e:
        identify_signs(params)
    assert str(e.value) == "sign identification: pulse on joint 1: deflection beyond 1 rad"
    assert len(calls) == 1


def test_the_pulse_is_on_its_joint_for_the_pulse_time_only(params, monkeypatch):
    """The disturbance each run gets: joint j's pulse torque at t = 0 and just before the
    pulse's end (0.0625 s - 1e-9 s), nothing from 1e-12 s before the end on (the margin that
    keeps a sample time a rounding below 0.0625 s out), nothing on other joints."""
    pulses = identification_pulses(params)
    seen = []

    def spy(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        seen.append(kwargs["disturbance"])
        return simulate(*args, **kwargs)

    monkeypatch.setattr(sg, "simulate", spy)
    identify_signs(params)
    end = params.damper.identify_pulse_time
    assert len(seen) == 6
    for j, d in enumerate(seen):
        on = np.zeros(6)
        on[j] = pulses[j]
        for t in (0.0, 0.5 * end, end - 1e-9):
            assert np.array_equal(d(t), on)
        for t in (end - 1e-12, end, end + 1.0 / 64.0, 1.0):
            assert np.array_equal(d(t), np.zeros(6))


def test_to_json_carries_every_field(ident):
    data = json.loads(ident.to_json())
    assert data["columns"] == list(SIGNALS)
    assert data["rows"] == ["u1", "u2", "u3", "u4", "u5", "u6"]
    for key, value in (("identified_signs", ident.matrix), ("used_signs", ident.used),
                       ("response_per_Nm_at_read_time", ident.response),
                       ("quasi_static_signs", ident.quasi_static),
                       ("quasi_static_response_per_Nm", ident.quasi_static_response),
                       ("pulse_torque_Nm", ident.pulse_torque)):
        assert np.array_equal(np.array(data[key]), value), key
    assert data["pulse_time_s"] == ident.pulse_time and data["read_time_s"] == ident.read_time
    assert len(data) == 10
    assert ident.to_json().startswith('{\n  "columns"')   # indent 2


# ---------------------------------------------------------------------------------------------
# The identification's key


def test_the_code_version_hashes_the_simulation_then_signs_py(tmp_path):
    """sha256 of the simulation's code version, then b"identify/signs.py\\0" and signs.py's
    bytes (the recipe the stored keys were made with); the default root is the package."""
    root = Path(sg.__file__).parents[1]
    h = hashlib.sha256(code_version(SIMULATION_PACKAGES, root).encode())
    h.update(b"identify/signs.py\0" + (root / "identify" / "signs.py").read_bytes())
    assert sg.identification_code_version(root) == h.hexdigest()
    assert sg.identification_code_version() == h.hexdigest()
    assert sg.identification_code_version(str(root)) == h.hexdigest()


def test_the_inputs_are_the_plant_groups_and_the_identify_entries(params):
    full = params.to_dict()
    inputs = identification_inputs(params)
    assert set(inputs) == {"gravity", "platform", "arm", "controller", "simulation", "damper"}
    for g in ("gravity", "platform", "arm", "controller", "simulation"):
        assert inputs[g] == full[g]
    assert inputs["damper"] == {k: full["damper"][k] for k in
                                ("identify_pulse_acceleration", "identify_pulse_time",
                                 "identify_read_time", "identify_window")}


def test_the_key_hashes_the_inputs_and_the_code(params, monkeypatch):
    """sha256 of the sorted JSON of the inputs plus ``code``; without ``code``, the running
    code's version (read once here, by a stub counting its calls)."""
    body = {**identification_inputs(params), "code": "abc"}
    want = hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()
    assert identification_key(params, "abc") == want
    assert identification_key(params, "abd") != want
    calls = []
    monkeypatch.setattr(sg, "identification_code_version", lambda: calls.append(1) or "abc")
    assert identification_key(params) == want and calls == [1]
    # a damper gain does not change it; an identify_* entry and the plant do
    gains = params.replace(**{"damper.kdp": 50.0, "damper.kdv": 2.0})
    assert identification_key(gains, "abc") == want
    pulse = params.replace(**{"damper.identify_pulse_time": 0.046875})
    assert identification_key(pulse, "abc") != want
    heavier = params.replace(**{"platform.mass": params.platform.mass * 1.01})
    assert identification_key(heavier, "abc") != want


# ---------------------------------------------------------------------------------------------
# The sign matrices and their files


def test_paper_signs_are_eq_15_and_need_no_code_version(params, monkeypatch):
    paper = params.replace(**{"damper.sign_source": "paper"})
    monkeypatch.setattr(sg, "identification_code_version",
                        lambda: pytest.fail("read the code version"))
    got = SignMatrices().resolve(paper)
    want = np.array(params.damper.paper_sign_matrix, float)
    assert got == {"sign_matrix": want.tolist(),
                   "sign_source": "paper eq. 15 (damper.sign_source = paper)"}
    assert all(type(v) is float for row in got["sign_matrix"] for v in row)
    m = SignMatrices().matrix(paper)
    assert m.dtype == float and np.array_equal(m, want)


def _counting(monkeypatch, used):
    calls = []

    class Fake:
        def __init__(self) -> None:
            self.used = used

    def fake(params, pulse_scale=1.0):  # noqa: ANN001, ANN202, ARG001
        calls.append(pulse_scale)
        return Fake()

    monkeypatch.setattr(sg, "identify_signs", fake)
    return calls


USED = np.array([[0] * 6, [1, -1, 1, -1, 1, -1], [-1, 1, -1, 1, -1, 1], [0] * 6, [0] * 6,
                 [0] * 6], float)


def test_identified_signs_are_identified_once_per_key_and_stored(params, tmp_path, monkeypatch):
    """Once per key and object; the file signs/<key>.json holds the key, the used matrix and
    the sha256 of those two as sorted JSON, one line; a fresh object reads it, not pulsing."""
    calls = _counting(monkeypatch, USED)
    monkeypatch.setattr(sg, "identification_code_version", lambda: "code-1")
    key = identification_key(params, "code-1")
    m = SignMatrices(tmp_path / "signs")
    got = m.resolve(params)
    assert got == {"sign_matrix": USED.tolist(),
                   "sign_source": f"identified by pulsing each joint (repro identify-signs), "
                                  f"identification {key[:16]}"}
    assert np.array_equal(m.matrix(params), USED) and calls == [1.0]
    text = (tmp_path / "signs" / f"{key}.json").read_text()
    assert text.endswith("}\n") and text.count("\n") == 1
    data = json.loads(text)
    body = {"key": key, "used_signs": USED.tolist()}
    assert data == {**body, "sha256": hashlib.sha256(
        json.dumps(body, sort_keys=True).encode()).hexdigest()}
    assert np.array_equal(SignMatrices(tmp_path / "signs").matrix(params), USED)
    assert calls == [1.0]
    # another key is identified again
    m.matrix(params.replace(**{"damper.identify_pulse_time": 0.046875}))
    assert calls == [1.0, 1.0]


def test_without_a_cache_dir_nothing_is_written_and_each_object_identifies(params, tmp_path,
                                                                           monkeypatch):
    calls = _counting(monkeypatch, USED)
    monkeypatch.chdir(tmp_path)
    m = SignMatrices()
    assert m.cache_dir is None and m._path("k") is None and m._cached("k") is None
    m.matrix(params)
    m.matrix(params)
    SignMatrices().matrix(params)
    assert calls == [1.0, 1.0] and list(tmp_path.iterdir()) == []


def test_the_code_version_is_read_once_per_object(params, monkeypatch):
    _counting(monkeypatch, USED)
    calls = []
    monkeypatch.setattr(sg, "identification_code_version", lambda: calls.append(1) or "c")
    m = SignMatrices()
    m.matrix(params)
    m.matrix(params.replace(**{"damper.identify_pulse_time": 0.046875}))
    assert calls == [1]


def test_a_damaged_file_is_identified_again_with_a_warning(params, tmp_path, monkeypatch):
    calls = _counting(monkeypatch, USED)
    monkeypatch.setattr(sg, "identification_code_version", lambda: "c")
    key = identification_key(params, "c")
    (tmp_path / f"{key}.json").write_text("{not json")
    with pytest.warns(UserWarning, match=r"^damaged sign matrix file, identifying it again: .*"
                                         r"not a sign matrix file"):
        assert np.array_equal(SignMatrices(tmp_path).matrix(params), USED)
    assert calls == [1.0]
    assert read_sign_file(tmp_path / f"{key}.json", key) == USED.tolist()   # rewritten valid


def test_remember_keeps_an_identification_in_memory_and_on_file(params, tmp_path, ident,
                                                                monkeypatch):
    calls = _counting(monkeypatch, USED)
    m = SignMatrices(tmp_path)
    m.remember(params, ident)
    assert np.array_equal(m.matrix(params), ident.used) and calls == []
    key = identification_key(params)
    assert read_sign_file(tmp_path / f"{key}.json", key) == ident.used.tolist()


def test_sign_matrix_uses_the_given_matrices_or_a_fresh_object(params, monkeypatch):
    calls = _counting(monkeypatch, USED)
    m = SignMatrices()
    assert np.array_equal(sg.sign_matrix(params, m), USED)
    assert np.array_equal(sg.sign_matrix(params, m), USED) and calls == [1.0]
    assert np.array_equal(sg.sign_matrix(params), USED) and calls == [1.0, 1.0]


def _write(path: Path, key: str, matrix, checksum: str | None = None) -> Path:
    body = {"key": key, "used_signs": matrix}
    path.write_text(json.dumps({**body, "sha256": checksum or sg._sign_checksum(body)}))
    return path


KEY = "ab" * 32


def test_a_valid_file_is_read_with_ints_or_floats(tmp_path):
    rows = [[1, 0, -1, 1.0, 0.0, -1.0]] * 6
    assert read_sign_file(_write(tmp_path / "f.json", KEY, rows), KEY) == rows
    assert read_sign_file(str(_write(tmp_path / "f.json", KEY, rows)), KEY) == rows


@pytest.mark.parametrize("matrix", [
    [[1] * 6] * 5,                                # five rows
    [[1] * 6] * 5 + [[1] * 5],                    # a row of five
    [[1] * 6] * 5 + [[1] * 6 + [1]],              # a row of seven
    [[1] * 6] * 5 + [[1, 1, 1, 1, 1, 2]],         # a 2
    [[1] * 6] * 5 + [[1, 1, 1, 1, 1, 0.5]],       # a 0.5
    [[1] * 6] * 5 + [[1, 1, 1, 1, 1, True]],      # a bool (== 1 but not a number here)
    [[1] * 6] * 5 + [[1, 1, 1, 1, 1, "1"]],       # a string
    [[1] * 6] * 5 + [[1, 1, 1, 1, 1, None]],
    [[1] * 6] * 5 + ["111111"],                   # a row that is not a list
    {"a": 1},                                     # not a list
    5, None,                                      # not a list, and without a length
    [[1] * 6] * 5 + [1],                          # a row that is a number
    [[1] * 6] * 7,
])
def test_a_file_that_is_not_a_6_by_6_matrix_of_signs_is_refused(tmp_path, matrix):
    path = _write(tmp_path / "f.json", KEY, matrix)
    with pytest.raises(ValueError) as e:
        read_sign_file(path, KEY)
    assert str(e.value) == f"{path}: used_signs is not a 6 x 6 matrix of -1, 0, 1"


def test_a_file_of_another_key_or_checksum_is_refused(tmp_path):
    rows = [[1] * 6] * 6
    other = "cd" * 32
    path = _write(tmp_path / "f.json", other, rows)
    with pytest.raises(ValueError) as e:
        read_sign_file(path, KEY)
    assert str(e.value) == f"{path}: holds identification {other[:16]}, not {KEY[:16]}"
    _write(path, KEY, rows, checksum="0" * 64)
    with pytest.raises(ValueError) as e:
        read_sign_file(path, KEY)
    assert str(e.value) == f"{path}: content does not match its checksum"
    # the checksum is read before the key: a damaged file of another key is damaged
    _write(path, other, rows, checksum="0" * 64)
    with pytest.raises(ValueError, match="does not match its checksum"):
        read_sign_file(path, KEY)


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", '{"key": "k", "used_signs": []}',
                                  '{"used_signs": [], "sha256": "x"}',
                                  '{"key": "k", "sha256": "x"}', "null"])
def test_a_file_that_is_not_a_sign_file_is_refused(tmp_path, text):
    path = tmp_path / "f.json"
    path.write_text(text)
    with pytest.raises(ValueError) as e:
        read_sign_file(path, KEY)
    assert str(e.value) == f"{path}: not a sign matrix file (bad JSON or missing entries)"
    assert e.value.__cause__ is None and e.value.__suppress_context__


def test_an_unreadable_file_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"^.*d: unreadable \(.*Is a directory"):
        (tmp_path / "d").mkdir()
        read_sign_file(tmp_path / "d", KEY)
    path = tmp_path / "f.json"
    path.write_bytes(b'{"key": "\xff"}')
    with pytest.raises(ValueError) as e:
        read_sign_file(path, KEY)
    assert str(e.value).startswith(f"{path}: unreadable (") and "utf-8" in str(e.value)
    assert e.value.__suppress_context__


def test_compare_with_paper_lists_joints_2_and_3_entry_by_entry():
    """12 rows: joint 2's six signals, then joint 3's; entries read as ints, agree where
    equal (here the paper differs in joint 2's alpha and joint 3's beta_dot)."""
    identified = np.zeros((6, 6))
    identified[1] = [1, -1, 1, -1, 1, -1]
    identified[2] = [-1, -1, 0, 1, 1, 1]
    paper = identified.copy()
    paper[1, 1] = 1
    paper[2, 5] = -1
    paper[0] = 1   # joint 1 is not compared
    rows = compare_with_paper(identified, paper)
    assert [(r["joint"], r["signal"]) for r in rows] == \
        [(j, s) for j in (2, 3) for s in SIGNALS]
    assert [r["identified"] for r in rows] == [1, -1, 1, -1, 1, -1, -1, -1, 0, 1, 1, 1]
    assert [r["paper"] for r in rows] == [1, 1, 1, -1, 1, -1, -1, -1, 0, 1, 1, -1]
    assert [r["agree"] for r in rows] == [True, False] + [True] * 9 + [False]
    assert all(type(r["identified"]) is int and type(r["paper"]) is int
               and type(r["agree"]) is bool for r in rows)


def test_a_stored_matrix_of_ints_is_handed_to_the_dampers_as_floats(params, tmp_path,
                                                                    monkeypatch):
    """A valid sign file may hold ints (JSON 1, not 1.0): ``matrix`` still gives floats."""
    calls = _counting(monkeypatch, USED)
    monkeypatch.setattr(sg, "identification_code_version", lambda: "c")
    key = identification_key(params, "c")
    _write(tmp_path / f"{key}.json", key, USED.astype(int).tolist())
    m = SignMatrices(tmp_path).matrix(params)
    assert m.dtype == np.float64 and np.array_equal(m, USED) and calls == []


def test_remember_keys_by_the_objects_code_version_read_once(params, tmp_path, ident,
                                                             monkeypatch):
    calls = []
    monkeypatch.setattr(sg, "identification_code_version", lambda: calls.append(1) or "c")
    m = SignMatrices(tmp_path)
    m.remember(params, ident)
    m.remember(params, ident)
    assert calls == [1]
    assert (tmp_path / f"{identification_key(params, 'c')}.json").exists()


def test_a_matrix_edited_under_its_old_checksum_is_refused(tmp_path):
    """The checksum covers the matrix: one entry changed, the file's old sha256 kept."""
    rows = [[1] * 6] * 6
    edited = [[1] * 6] * 5 + [[1, 1, 1, 1, 1, -1]]
    old = sg._sign_checksum({"key": KEY, "used_signs": rows})
    path = _write(tmp_path / "f.json", KEY, edited, checksum=old)
    with pytest.raises(ValueError, match="does not match its checksum"):
        read_sign_file(path, KEY)
    assert old != sg._sign_checksum({"key": KEY, "used_signs": edited})


def test_the_checksum_is_of_canonical_json_whatever_the_order_of_entries():
    rows = [[1] * 6] * 6
    assert sg._sign_checksum({"used_signs": rows, "key": KEY}) == \
        sg._sign_checksum({"key": KEY, "used_signs": rows})
