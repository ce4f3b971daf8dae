"""Tests of ``repro animate`` (repro.analysis.scene, repro.figures.animate, repro.cli_animate):
frame
count and time sampling, the drawn arm against independent kinematics and the stored end point,
unstable runs ending at their last sample and marked, MP4/GIF/PNG written and decodable, run
names resolved, bad input as one line and exit status 2."""

from __future__ import annotations

import math
import shutil

import imageio_ffmpeg
import numpy as np
import pandas as pd
import pytest
import synthetic_runs as syn
from click.testing import CliRunner
from PIL import Image

import repro.figures.animate as anim
import repro.runs.store
from repro.analysis.scene import animation_times, build_scene, frame_times, peak_time, sample_at
from repro.cli import main
from repro.cli_animate import resolve_run
from repro.figures.style import style
from repro.loop.execute import execute_run
from repro.model.params import ParamsError
from repro.model.plant import rot_x, rot_y
from repro.model.puma import ArmModel, end_effector_position
from repro.model.sensors import Layout, exact_readings
from repro.runs.experiment import load_experiment, run_config
from repro.runs.store import RunStore, StoredRun

FIG8 = load_experiment("fig8")


def fig8_config(spec: str = "nn", **run_changes) -> dict:
    config = run_config(FIG8, FIG8.run(spec))
    config["run"].update(run_changes)
    return config


def short_columns(duration: float = 1.0, stop: float | None = None) -> dict[str, np.ndarray]:
    """A synthetic run with every deflection moving (the helper's alpha and beta are zero) and
    rope readings that are eq. 6 of them (the helper's are not)."""
    cols = syn.columns(duration=duration, motion_time=0.6, amp=2e-3, stop=stop)
    t = cols["t"]
    cols["alpha"] = 3e-3 * np.sin(2 * math.pi * 2.6 * t) - 6.5e-3
    cols["beta"] = 2e-3 * np.cos(2 * math.pi * 3.9 * t) - 8.4e-3
    cols["gamma"] = cols["gamma"] - 0.0166
    delta = np.column_stack([cols["gamma"], cols["alpha"], cols["beta"]])
    m = exact_readings(Layout(FIG8.params.sensors.sx, FIG8.params.sensors.sz), delta)
    for i in range(3):
        cols[f"m{i + 1}"] = m[:, i]
    return cols


def stored(store: RunStore, cols: dict, label: str, status: str = "ok", **run_changes):
    reason = "" if status == "ok" else f"deflection gamma beyond its bound at t = {cols['t'][-1]}"
    config = fig8_config("nn", label=label, **run_changes)  # a config of its own
    path = store.put(config, cols, status=status, reason=reason, label=label)
    return StoredRun(path, repro.runs.store.read_metadata(path)).with_label(label)


@pytest.fixture()
def store(tmp_path):
    return RunStore(tmp_path / "data")


@pytest.fixture(scope="module")
def fig_store(tmp_path_factory):
    """A store holding synthetic runs under the shipped experiments' configs (fig8:nn ...)."""
    store = RunStore(tmp_path_factory.mktemp("figs") / "data")
    syn.store_figure_runs(store)
    return store


@pytest.fixture()
def short(store):
    return stored(store, short_columns(1.0), "short", duration=1.0)


@pytest.fixture()
def unstable(store):
    # stops between samples: its last stored sample is at 78/64 = 1.21875 s
    return stored(store, short_columns(2.0, stop=1.23), "unstable", "unstable", duration=2.0)


def independent_end_point(params, delta, theta):
    """eq. 6's base motion on the fixed-base PUMA model (puma.py), not the plant's tree:
    p = [0, 0, gamma] + Ry(-alpha) Rx(-beta) (mount_offset + p_arm(theta))."""
    gamma, alpha, beta = delta
    p0 = np.asarray(params.arm.mount_offset) + end_effector_position(
        ArmModel.from_params(params), theta)
    return np.array([0.0, 0.0, gamma]) + rot_y(-alpha) @ rot_x(-beta) @ p0


def figure_of(runs, times, magnification):
    with style():
        return anim.AnimationFigure(build_scene(runs, times, magnification))


# ---------------------------------------------------------------------------------------------
# Time sampling


@pytest.mark.parametrize(("duration", "fps"), [(1.0, 20.0), (1.0, 7.0), (2.5, 12.0),
                                               (0.3, 64.0)])
def test_frame_count_is_duration_times_rate_plus_the_first_frame(duration, fps):
    times = frame_times(0.0, duration, fps)
    assert len(times) == math.ceil(duration * fps) + 1
    assert times[0] == 0.0 and times[-1] == duration
    np.testing.assert_allclose(np.diff(times)[:-1], 1.0 / fps, rtol=1e-12)


def test_each_frame_shows_the_sample_at_or_just_before_its_time():
    t = np.arange(65) / 64.0
    times = frame_times(0.0, 1.0, 20.0)
    idx = sample_at(t, times)
    assert np.all(t[idx] <= times + 1e-12)
    assert np.all(times < np.append(t, np.inf)[idx + 1])  # and the next sample is later
    # a frame time on a sample instant (0.25 s = 16/64) shows that sample, not the one before
    assert idx[5] == 16


def test_rendered_video_has_the_frames_of_the_run(short, tmp_path):
    result = anim.render_animation([short], tmp_path / "a.mp4", fps=15.0, poster=False)
    assert result.frames == math.ceil(1.0 * 15.0) + 1 == 16
    assert result.duration == pytest.approx(1.0)
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(result.videos["mp4"]))
    assert frames == result.frames
    limited = anim.render_animation([short], tmp_path / "b.gif", fps=10.0, duration=0.45,
                                    formats=("gif",), poster=False)
    assert limited.frames == math.ceil(0.45 * 10.0) + 1
    with Image.open(limited.videos["gif"]) as im:
        assert im.n_frames == limited.frames


# ---------------------------------------------------------------------------------------------
# Geometry as drawn


@pytest.mark.parametrize("magnification", [1.0, 35.0])
def test_drawn_end_point_is_the_kinematics_of_the_stored_sample(short, magnification):
    params = load_params_from_run(short)
    times = animation_times([short], 20.0)
    fig = figure_of([short], times, magnification)
    panel = fig.panels[0]
    t = short.t
    delta = short.to_pandas()[["gamma", "alpha", "beta"]].to_numpy()
    theta = short.to_pandas()[[f"theta{i}" for i in range(1, 7)]].to_numpy()
    for k in (0, 3, 11, len(times) - 1):
        fig.show(k)
        i = int(np.flatnonzero(t <= times[k] + 1e-9)[-1])  # sample at or just before
        drawn = np.array([c[0] for c in panel.end_point.get_data_3d()])
        d = delta[0] + magnification * (delta[i] - delta[0])
        np.testing.assert_allclose(drawn, independent_end_point(params, d, theta[i]),
                                   rtol=0, atol=1e-12)
        # the arm's stick figure ends there, and the ropes' tops are eq. 6's sensor points
        arm = np.array(panel.arm.get_data_3d()).T
        np.testing.assert_allclose(arm[-1], drawn, atol=1e-15)
        layout = Layout(params.sensors.sx, params.sensors.sz)
        tops_z = [line.get_data_3d()[2][1] for line in panel.ropes]
        np.testing.assert_allclose(tops_z, exact_readings(layout, d), rtol=0, atol=1e-12)


def load_params_from_run(run):
    from repro.analysis.scene import run_params

    return run_params(run.config, run.label)


def test_real_run_end_point_is_the_stored_one(store):
    config = fig8_config("kd0", duration=0.5)
    outcome = execute_run(config)
    assert outcome.status == "ok"
    path = store.put(config, outcome.columns, label="real")
    run = resolve_run(str(path), store)
    times = animation_times([run], 20.0)
    fig = figure_of([run], times, 1.0)
    ee = run.to_pandas()[["x_ee", "y_ee", "z_ee"]].to_numpy()
    for k in range(len(times)):
        fig.show(k)
        drawn = np.array([c[0] for c in fig.panels[0].end_point.get_data_3d()])
        i = fig.scene.runs[0].geometry.index[k]
        np.testing.assert_allclose(drawn, ee[i], rtol=0, atol=1e-12)


def test_magnification_zero_freezes_the_platform_at_its_start(short):
    times = animation_times([short], 10.0)
    g = build_scene([short], times, 0.0).runs[0].geometry
    np.testing.assert_allclose(g.platform, np.broadcast_to(g.platform_ref, g.platform.shape),
                               atol=1e-15)
    assert np.ptp(g.rope_top, axis=0).max() < 1e-15


# ---------------------------------------------------------------------------------------------
# Unstable runs


def test_unstable_run_ends_at_its_last_sample_and_says_so(unstable, short):
    t_last = 78 / 64
    assert unstable.t[-1] == t_last
    times = animation_times([unstable], 20.0)
    assert times[-1] == t_last and len(times) == math.ceil(t_last * 20.0) + 1
    fig = figure_of([unstable], times, 50.0)
    panel = fig.panels[0]
    fig.show(0)
    assert not panel.stop_text.get_visible()
    fig.show(len(times) - 1)
    assert panel.stop_text.get_visible()
    assert panel.stop_text.get_text() == "unstable at t = 1.22 s"
    assert fig.scene.runs[0].geometry.index[-1] == len(unstable.t) - 1
    assert panel.time_text.get_text() == f"t = {t_last:.3f} s"
    # beside a run that goes on, it stays at its last sample, marked, until the end
    times2 = animation_times([unstable, syn_ok_run(short)], 20.0)
    fig2 = figure_of([unstable, syn_ok_run(short)], times2, 50.0)
    view = fig2.scene.runs[0]
    after = times2 >= t_last
    assert after.any() and np.all(view.geometry.index[after] == len(unstable.t) - 1)
    np.testing.assert_array_equal(view.stopped, after)


def syn_ok_run(short):
    """The short run stretched to 2 s (a longer ok run to put beside the unstable one)."""
    cols = short_columns(2.0)
    return StoredRun.from_frame("long", pd.DataFrame(cols), config=short.config)


def test_trailing_non_finite_sample_is_not_drawn(store):
    cols = short_columns(2.0, stop=1.23)
    for c in ("gamma", "theta2"):
        cols[c] = cols[c].copy()
        cols[c][-1] = np.nan
    run = stored(store, cols, "nan-end", "unstable", duration=2.0, seed=99)
    times = animation_times([run], 20.0)
    assert times[-1] == run.t[-2]
    scene = build_scene([run], times, 50.0)
    assert np.all(np.isfinite(scene.runs[0].geometry.arm))
    assert scene.runs[0].note == f"unstable at t = {run.t[-2]:.2f} s"


# ---------------------------------------------------------------------------------------------
# Files


def test_mp4_gif_and_poster_are_written_and_decode(short, tmp_path):
    result = anim.render_animation([short, short], tmp_path / "out" / "two.mp4", fps=10.0,
                                   formats=("mp4", "gif"))
    assert set(result.videos) == {"mp4", "gif"} and result.size == (1120, 720)
    assert result.render_time > 0 and not result.notes
    with style():
        fig = anim.AnimationFigure(build_scene([short, short],
                                               animation_times([short], 10.0), 50.0))
        fig.show(0)
        first = fig.rgb().astype(float)
    reader = imageio_ffmpeg.read_frames(str(result.videos["mp4"]))
    meta = next(reader)
    assert tuple(meta["size"]) == result.size
    decoded = np.frombuffer(next(reader), dtype=np.uint8).reshape(720, 1120, 3)
    reader.close()
    # lossy H.264 of the same picture: close on average
    assert np.abs(decoded - first).mean() < 4.0
    with Image.open(result.videos["gif"]) as im:
        assert im.size == result.size and im.n_frames == result.frames
        gif0 = np.asarray(im.convert("RGB"), dtype=float)
    assert np.abs(gif0 - first).mean() < 4.0
    with Image.open(result.poster) as im:
        assert im.format == "PNG" and im.size == result.size
    assert not list((tmp_path / "out").glob(".*"))  # no temporary files left
    assert all(size > 0 for size in result.sizes.values())


def test_gif_is_the_fallback_without_ffmpeg(short, tmp_path, monkeypatch):
    monkeypatch.setattr(anim, "ffmpeg_exe", lambda: None)
    result = anim.render_animation([short], tmp_path / "a.mp4", fps=5.0, poster=False)
    assert set(result.videos) == {"gif"} and result.videos["gif"].suffix == ".gif"
    assert "GIF" in result.notes[0]
    assert not (tmp_path / "a.mp4").exists()


def test_poster_default_is_the_largest_reading_change(store, tmp_path):
    cols = short_columns(1.0)
    cols["m1"] = cols["m1"].copy()
    cols["m1"][40] += 0.01  # a 10 mm spike at t = 40/64 s, beyond everything else
    run = stored(store, cols, "spike", duration=1.0, seed=98)
    assert peak_time([run]) == 40 / 64
    assert peak_time([run], stop=0.5) < 0.5
    path = anim.render_poster([run], tmp_path / "p.png")
    with Image.open(path) as im:
        assert im.size == (560, 720)


def test_code_version_ignores_the_animation_modules(tmp_path, monkeypatch):
    pkg = tmp_path / "repro"
    import repro.provenance

    shutil.copytree(repro.provenance._PACKAGE_DIR, pkg,
                    ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(repro.provenance, "_PACKAGE_DIR", pkg)
    before = repro.provenance.code_version()
    for name in ("analysis/scene.py", "cli_animate.py", "figures/animate.py"):
        (pkg / name).write_text((pkg / name).read_text() + "\n# edited\n")
    assert repro.provenance.code_version() == before
    (pkg / "model/plant.py").write_text((pkg / "model/plant.py").read_text() + "\n# edited\n")
    assert repro.provenance.code_version() != before  # the check can fail


# ---------------------------------------------------------------------------------------------
# Run names and the command line


def test_run_names_resolve_to_the_same_stored_run(fig_store):
    store = fig_store
    by_label = resolve_run("fig8:nn", store)
    key = store.key_for(fig8_config("nn"))
    for name in (key, key[:12], str(store.path_for(key))):
        run = resolve_run(name, store)
        assert run.label == name
        pd.testing.assert_frame_equal(run.to_pandas(), by_label.to_pandas())
    with pytest.raises(LookupError, match=r"repro run fig8' first"):
        resolve_run("fig8:nn", RunStore(store.root.parent / "empty"))
    for bad, why in (("fig8:nope", "no run labelled"), ("fig99:nn", "unknown experiment"),
                     ("abcdef", "no stored run"), ("no such thing", "expected a run key"),
                     ("missing.parquet", "no such run file")):
        with pytest.raises(ParamsError, match=why):
            resolve_run(bad, store)


def invoke(*args):
    return CliRunner().invoke(main, ["animate", *args])


def test_cli_writes_the_video_and_the_poster(fig_store, tmp_path):
    out = tmp_path / "v" / "fig8.mp4"
    r = invoke("fig8:nn", "fig8:kd0", "--data-dir", str(fig_store.root), "-o", str(out),
               "--duration", "0.5", "--fps", "10", "--format", "both")
    assert r.exit_code == 0, r.output
    assert out.exists() and out.with_suffix(".gif").exists() and out.with_suffix(".png").exists()
    assert "6 frames at 10 fps" in r.output
    r = invoke("fig8:nn", "--data-dir", str(fig_store.root), "--fig-dir", str(tmp_path / "f"),
               "--duration", "0.2", "--no-poster")
    assert r.exit_code == 0, r.output
    assert [p.name for p in (tmp_path / "f").iterdir()] == ["animation-fig8-nn.mp4"]


def test_cli_help_states_the_library_defaults():
    r = CliRunner().invoke(main, ["animate", "--help"])
    assert r.exit_code == 0
    text = " ".join(r.output.split())
    assert f"default {anim.DEFAULT_FPS:g}" in text
    assert f"default {anim.DEFAULT_MAGNIFICATION:g}" in text


@pytest.mark.parametrize(("args", "message"), [
    (["fig8:nn", "--fps", "0"], "fps: expected a number > 0"),
    (["fig8:nn", "--fps", "-5"], "fps: expected a number > 0"),
    (["fig8:nn", "--magnification", "-1"], "magnification"),
    (["fig8:nn", "--duration", "0"], "duration"),
    (["fig8:nope"], "no run labelled 'nope'"),
    (["0123456789"], "no stored run with this key"),
    (["fig8:nn", "-o", "video.avi"], "expected a .mp4 or .gif"),
    (["fig8:nn", "-o", "v.mp4", "--format", "gif"], "does not match"),
    (["fig8:nn", "fig8:nn", "fig8:nn", "fig8:nn", "fig8:nn"], "at most 4"),
])
def test_cli_bad_input_is_one_line_and_exit_2(fig_store, args, message):
    r = invoke(*args, "--data-dir", str(fig_store.root))
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.output


def test_cli_missing_run_and_unwritable_output_exit_2(fig_store, tmp_path):
    (tmp_path / "nothing").mkdir()  # an empty store (a missing one is refused: issue 34)
    r = invoke("fig8:kd0", "--data-dir", str(tmp_path / "nothing"))
    assert r.exit_code == 2
    assert r.output.strip().splitlines() == [
        f"error: fig8:kd0: run 'kd0' of fig8 is not stored in {tmp_path / 'nothing'}; "
        "run 'repro run fig8' first"]
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    r = invoke("fig8:nn", "--data-dir", str(fig_store.root), "-o", str(blocker / "v.mp4"))
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "is not a directory" in lines[0]
