"""Animations of stored runs (``repro animate``): drawing and encoding only.

The arrays come from :mod:`repro.analysis.scene` (the arm, the X platform and the ropes in world
coordinates, the sensor traces, frame by frame); this module draws them and never recomputes a
model quantity. One column per run: the 3-D scene above its sensor traces (the reading's change
from t = 0 in mm, as Figs. 7-9), with a cursor at the sample shown. Frames are rendered
headless on an Agg canvas in the pinned style, then encoded to MP4 (H.264 through the ffmpeg
binary that ``imageio-ffmpeg`` ships) and/or GIF (Pillow; also the fallback when no ffmpeg is
available). A still poster frame (PNG) comes from the same drawing.

Entry points: :func:`render_animation` (video + poster, what the CLI calls) and
:func:`render_poster` (one still, for the report).
"""

from __future__ import annotations

import io
import math
import os
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.gridspec import GridSpec

from repro.analysis.scene import (
    DEFAULT_SENSORS,
    FLOOR_Z,
    RunView,
    Scene,
    animation_times,
    build_scene,
    peak_time,
)
from repro.figures.style import new_figure, style
from repro.fileio import atomic_write, atomic_write_bytes, write_target
from repro.model.params import ParamsError

#: Frames per second by default: 20 frames per second is smooth enough for the platform's
#: 2.5-4 Hz modes (5-8 frames per period) and keeps an 8 s run at 161 frames.
DEFAULT_FPS = 20.0
#: Default drawing magnification of the deflection's change from t = 0: in Fig. 8's runs it is
#: up to 4 mrad of tilt and 0.6 mm of heave during the motion (``repro run fig8``), which x50
#: turns into 0.2 rad (11 degrees) and 3 cm on screen; the residual vibration of 0.1 mm after
#: the motion stays small, as it is.
DEFAULT_MAGNIFICATION = 50.0
#: Most frames per second: beyond a video player's rates (and 4x the 64 Hz samples, so more
#: frames only repeat samples); 1e9 would allocate a frame list the size of the memory.
MAX_FPS = 240.0
#: Largest magnification: 1e5 draws a 0.1 mm residual vibration as 10 m, already off the
#: view; beyond it the drawn platform's coordinates overflow the renderer's transforms.
MAX_MAGNIFICATION = 1e5
#: Size of one run's column, inches at ``DPI``: 560 x 720 px, multiples of 16 (H.264's
#: macroblocks, so ffmpeg need not rescale).
PANEL_SIZE = (5.6, 7.2)
DPI = 100
#: Video formats written by :func:`render_animation`.
FORMATS = ("mp4", "gif")
#: Camera of the 3-D view, degrees: from the front right, a little above the platform.
VIEW = {"elev": 16.0, "azim": -58.0}
#: Colours of the drawn parts.
COLOURS = {"arm": "0.25", "platform": "C0", "rope": "C2", "end": "C3", "stop": "C3"}


class AnimationError(ParamsError):
    """Bad animation input (rate, output path, format): one line, exit status 2 in the CLI."""


class EncodingError(AnimationError):
    """ffmpeg failed to encode the video (its exit status, its last message): one line, exit
    status 2 in the CLI, and no video file left behind."""


ProgressCallback = Callable[[int, int, str], None]


@dataclass(frozen=True)
class AnimationResult:
    """What :func:`render_animation` wrote: the videos by format, the poster (or None), the
    number of frames, the frame rate (1/s), the run time shown (s), the frame size (px), the
    wall time of rendering and encoding (s) and notes (e.g. a GIF written instead of an MP4)."""

    videos: dict[str, Path]
    poster: Path | None
    frames: int
    fps: float
    duration: float
    size: tuple[int, int]
    render_time: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def sizes(self) -> dict[str, int]:
        """File sizes (bytes) of the videos and the poster."""
        out = {fmt: p.stat().st_size for fmt, p in self.videos.items()}
        if self.poster is not None:
            out["png"] = self.poster.stat().st_size
        return out


# ---------------------------------------------------------------------------------------------
# Drawing


class _Panel:
    """The artists of one run's column (3-D scene and traces), updated per frame."""

    def __init__(self, fig: Figure, gs: GridSpec, col: int, scene: Scene,
                 view: RunView) -> None:
        self.view = view
        g = view.geometry
        ax = fig.add_subplot(gs[0, col], projection="3d")
        self.ax3d = ax
        lo, hi = scene.lower.copy(), scene.upper.copy()
        pad = 0.05 * float(np.max(hi - lo))
        lo, hi = lo - pad, hi + pad
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo), zoom=1.05)  # equal scale on the three axes
        ax.view_init(**VIEW)
        ax.set_xlabel("x (m)", labelpad=-4)
        ax.set_ylabel("y (m)", labelpad=-4)
        ax.set_zlabel("z (m)", labelpad=-2)
        ax.tick_params(pad=-1)
        what = view.title or view.name
        title = what if view.status == "ok" else f"{what} ({view.status})"
        ax.set_title(title)
        # the floor the ropes stand on, and the sensors' feet (fixed)
        fx = [lo[0], hi[0], hi[0], lo[0], lo[0]]
        fy = [lo[1], lo[1], hi[1], hi[1], lo[1]]
        ax.plot(fx, fy, [FLOOR_Z] * 5, color="0.7", linewidth=0.6)
        feet = g.rope_foot
        ax.plot(feet[:, 0], feet[:, 1], feet[:, 2], linestyle="none", marker="s",
                markersize=4, color=COLOURS["rope"])
        for i, p in enumerate(feet, start=1):
            ax.text(p[0], p[1], p[2], f" {i}", fontsize=7, color=COLOURS["rope"])
        ref = g.platform_ref  # the X at t = 0, faint, to see the (magnified) deflection against
        for seg in ref:
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="0.75", linewidth=1.0,
                    linestyle="--")
        self.x_arms = [ax.plot([], [], [], color=COLOURS["platform"], linewidth=3.0)[0]
                       for _ in range(2)]
        self.ropes = [ax.plot([], [], [], color=COLOURS["rope"], linewidth=0.9)[0]
                      for _ in range(3)]
        self.arm = ax.plot([], [], [], color=COLOURS["arm"], linewidth=2.5,
                           solid_capstyle="round")[0]
        self.joints = ax.plot([], [], [], linestyle="none", marker="o", markersize=3.5,
                              color="0.1")[0]
        self.end_point = ax.plot([], [], [], linestyle="none", marker="o", markersize=5,
                                 color=COLOURS["end"])[0]
        self.time_text = ax.text2D(0.02, 0.97, "", transform=ax.transAxes, va="top")
        self.stop_text = ax.text2D(0.5, 0.88, view.note, transform=ax.transAxes, ha="center",
                                   color=COLOURS["stop"], fontsize=10, fontweight="bold",
                                   visible=False)
        # traces
        self.cursors, self.dots, self.trace_axes = [], [], []
        for row, column in enumerate(scene.sensors, start=1):
            tax = fig.add_subplot(gs[row, col])
            y = view.traces[column]
            tax.plot(view.trace_t, y, color="C0", linewidth=0.9)
            if scene.span[1] > scene.span[0]:
                tax.set_xlim(*scene.span)
            tax.set_ylabel(f"{column} - {column}(0) (mm)")
            if row == len(scene.sensors):
                tax.set_xlabel("t (s)")
            self.cursors.append(tax.axvline(scene.times[0], color="0.3", linewidth=0.8))
            self.dots.append(tax.plot([], [], marker="o", markersize=4, color=COLOURS["end"])[0])
            self.trace_axes.append(tax)
        self.moving = [*self.x_arms, *self.ropes, self.arm, self.joints, self.end_point,
                       self.time_text, self.stop_text, *self.cursors, *self.dots]
        for artist in self.moving:
            artist.set_animated(True)  # drawn per frame on the kept background (blitting)

    def show(self, k: int) -> None:
        """Set every artist to frame ``k``."""
        g = self.view.geometry
        for line, seg in zip(self.x_arms, g.platform[k], strict=True):
            line.set_data_3d(seg[:, 0], seg[:, 1], seg[:, 2])
        for line, top, foot in zip(self.ropes, g.rope_top[k], g.rope_foot, strict=True):
            line.set_data_3d([foot[0], top[0]], [foot[1], top[1]], [foot[2], top[2]])
        arm = g.arm[k]
        self.arm.set_data_3d(arm[:, 0], arm[:, 1], arm[:, 2])
        j = g.joints[k]
        self.joints.set_data_3d(j[:, 0], j[:, 1], j[:, 2])
        e = g.end_point[k]
        self.end_point.set_data_3d([e[0]], [e[1]], [e[2]])
        t, i = float(g.t[k]), int(g.index[k])
        self.time_text.set_text(f"t = {t:.3f} s")
        self.stop_text.set_visible(bool(self.view.stopped[k]))
        for cursor, dot, column in zip(self.cursors, self.dots, self.view.traces, strict=True):
            cursor.set_xdata([t, t])
            dot.set_data([t], [self.view.traces[column][i]])


class AnimationFigure:
    """The figure of a :class:`repro.analysis.scene.Scene`: :meth:`show` sets frame ``k``,
    :meth:`rgb`
    renders it. Build it inside :func:`repro.figures.style.style`."""

    def __init__(self, scene: Scene, dpi: float = DPI) -> None:
        self.scene = scene
        n = len(scene.runs)
        self.fig = new_figure(figsize=(PANEL_SIZE[0] * n, PANEL_SIZE[1]), dpi=dpi)
        gs = self.fig.add_gridspec(1 + len(scene.sensors), n,
                                   height_ratios=[3.2] + [1.0] * len(scene.sensors))
        self.panels = [_Panel(self.fig, gs, col, scene, view)
                       for col, view in enumerate(scene.runs)]
        self.fig.suptitle(f"platform deflection x{scene.magnification:g} (its change from t = 0)")
        # share each sensor's scale between the runs, so their amplitudes compare at a glance
        for row in range(len(scene.sensors)):
            axes = [p.trace_axes[row] for p in self.panels]
            lo = min(a.get_ylim()[0] for a in axes)
            hi = max(a.get_ylim()[1] for a in axes)
            for a in axes:
                a.set_ylim(lo, hi)
        self._background: Any = None

    def show(self, k: int) -> None:
        """Set every run's artists to frame ``k``."""
        if not 0 <= k < self.scene.frames:
            raise IndexError(f"frame {k} of {self.scene.frames}")
        for p in self.panels:
            p.show(k)

    def rgba(self) -> np.ndarray:
        """The current frame as an (H, W, 4) uint8 array (a view of the canvas's buffer,
        valid until the next frame is drawn).

        The first call draws the whole figure without the moving artists (lays it out with the
        pinned style's constrained layout, then keeps the positions, the same for every frame)
        and keeps that background; every call then restores it and draws only the moving
        artists on it (blitting: the axes, ticks and traces cost most of a full draw)."""
        canvas = self.fig.canvas
        if self._background is None:
            canvas.draw()
            self.fig.set_layout_engine("none")
            self._background = canvas.copy_from_bbox(self.fig.bbox)
        canvas.restore_region(self._background)
        for p in self.panels:
            for artist in p.moving:
                artist.axes.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())

    def rgb(self) -> np.ndarray:
        """The current frame as an (H, W, 3) uint8 array (a copy)."""
        return np.ascontiguousarray(self.rgba()[:, :, :3])

    def png(self) -> bytes:
        """The current frame (as :meth:`rgb` renders it) as PNG bytes."""
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(self.rgb()).save(buf, format="PNG")
        return buf.getvalue()


# ---------------------------------------------------------------------------------------------
# Encoding


def ffmpeg_exe() -> str | None:
    """The ffmpeg binary imageio-ffmpeg ships (or finds), or None if there is none."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return None


class _Mp4Writer:
    """H.264 MP4 through the ffmpeg binary (:func:`ffmpeg_exe`), fed raw RGBA frames on its
    standard input and written under a temporary name, renamed over ``path`` only when ffmpeg
    exits with status 0 and left a non-empty file; otherwise :class:`EncodingError` (one line,
    with ffmpeg's last message) and no file at ``path``."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float) -> None:
        from fractions import Fraction

        exe = ffmpeg_exe()
        if exe is None:
            raise EncodingError(f"{path}: no ffmpeg binary found (imageio-ffmpeg)")
        path = write_target(path)  # a link written through; a device or FIFO refused
        self.path = path
        self.tmp = path.parent / f".{path.stem}.{os.getpid()}.tmp{path.suffix}"
        self.log = tempfile.TemporaryFile()
        w, h = size
        # the canvas's RGBA bytes go to ffmpeg as they are (it drops the alpha channel); the
        # options are imageio-ffmpeg's write_frames(codec="libx264", pix_fmt_out="yuv420p",
        # quality=6), whose generator never reports ffmpeg's exit status
        cmd = [exe, "-y", "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{w}x{h}",
               "-pix_fmt", "rgba", "-r", str(Fraction(fps).limit_denominator()), "-i", "-",
               "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", "20"]
        if w % 16 or h % 16:  # H.264 players want whole macroblocks
            cmd += ["-vf", f"scale={w + (-w) % 16}:{h + (-h) % 16}"]
        cmd += ["-v", "error", str(self.tmp)]
        try:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE,
                                         stdout=subprocess.DEVNULL, stderr=self.log)
        except OSError as e:
            self.log.close()
            raise EncodingError(f"{path}: cannot start ffmpeg {exe} ({e.strerror or e})") from None

    def _message(self) -> str:
        """ffmpeg's last line on stderr ("" if none)."""
        self.log.seek(0)
        lines = self.log.read().decode(errors="replace").strip().splitlines()
        return lines[-1].strip() if lines else ""

    def _fail(self, what: str) -> EncodingError:
        self.abort()
        message = self._message()
        self.log.close()
        return EncodingError(f"{self.path}: ffmpeg {what}" + (f": {message}" if message else "")
                             + "; no video written")

    def add(self, rgba: np.ndarray) -> None:
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(rgba.tobytes())
        except OSError:  # BrokenPipeError: ffmpeg quit early
            self.proc.wait()
            raise self._fail(f"stopped (exit status {self.proc.returncode})") from None

    def close(self) -> Path:
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.close()
        except OSError:
            pass  # its exit status says what happened
        status = self.proc.wait()
        if status != 0:
            raise self._fail(f"failed (exit status {status})")
        if not self.tmp.is_file() or self.tmp.stat().st_size == 0:
            raise self._fail("exited 0 but left no video file")
        os.replace(self.tmp, self.path)
        self.log.close()
        return self.path

    def abort(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
        self.tmp.unlink(missing_ok=True)


class _GifWriter:
    """Animated GIF through Pillow: every frame mapped onto the first frame's 256-colour
    palette (the drawing's few flat colours), without dithering, looping."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path, self.fps = path, fps
        self.frames: list[Any] = []

    def add(self, rgba: np.ndarray) -> None:
        from PIL import Image

        img = Image.fromarray(rgba).convert("RGB")
        if not self.frames:
            self.frames.append(img.quantize(colors=256, method=Image.Quantize.MEDIANCUT,
                                            dither=Image.Dither.NONE))
        else:
            self.frames.append(img.quantize(palette=self.frames[0], dither=Image.Dither.NONE))

    def close(self) -> Path:
        first, *rest = self.frames
        # GIF delays are whole centiseconds: 20 fps is exact, other rates are rounded
        delay = max(10, int(round(100.0 / self.fps)) * 10)
        # optimize: Pillow stores only each frame's changed region with the colours it uses
        # (8x smaller than whole frames for Fig. 8's two runs)
        atomic_write(self.path, lambda f: first.save(f, format="GIF", save_all=True,
                                                      append_images=rest, duration=delay,
                                                      loop=0, optimize=True))
        return self.path

    def abort(self) -> None:
        self.frames.clear()


def _check_output(out: Path) -> None:
    """Raise :class:`AnimationError` (one line) if files cannot be written beside ``out``."""
    parent = out.parent
    existing = next((p for p in (parent, *parent.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise AnimationError(f"{out}: {existing} is not a directory")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise AnimationError(f"{out}: cannot create {parent} ({e.strerror or e})") from None
    if out.is_dir():
        raise AnimationError(f"{out}: is a directory, not an output file")
    if not os.access(parent, os.W_OK):
        raise AnimationError(f"{out}: its directory {parent} is not writable")


def _check_number(name: str, value: float, minimum: float, strict: bool, unit: str,
                  maximum: float = math.inf) -> None:
    ok = math.isfinite(value) and (value > minimum if strict else value >= minimum)
    if not ok:
        rel = ">" if strict else ">="
        raise AnimationError(f"{name}: expected a number {rel} {minimum:g}{unit}, got {value:g}")
    if value > maximum:
        raise AnimationError(f"{name}: expected at most {maximum:g}{unit}, got {value:g}")


def render_animation(runs: Sequence[Any], out: str | Path, *, fps: float = DEFAULT_FPS,
                     magnification: float = DEFAULT_MAGNIFICATION,
                     duration: float | None = None, formats: Sequence[str] = ("mp4",),
                     sensors: Sequence[str] = DEFAULT_SENSORS, poster: bool = True,
                     poster_time: float | None = None, dpi: float = DPI,
                     progress: ProgressCallback | None = None) -> AnimationResult:
    """Animate stored ``runs`` side by side and write ``out`` with each format's suffix
    (``out.with_suffix(".mp4")``, ``".gif"``) and, with ``poster``, ``out.with_suffix(".png")``.

    ``runs``: :class:`repro.runs.store.StoredRun` with
    their stored config (labels name the columns). Frames at ``fps`` (1/s), each showing every
    run's stored sample at or just before the frame's time, from the first sample to the last
    one (or for ``duration`` s); deflection change from t = 0 drawn ``magnification`` times.
    An MP4 is written with ffmpeg; if there is none, a GIF instead (said in ``notes``).
    ``progress(done, total, message)`` is called after each frame.
    """
    _check_number("fps", fps, 0.0, True, " frames per second", MAX_FPS)
    _check_number("magnification", magnification, 0.0, False, "", MAX_MAGNIFICATION)
    if duration is not None:
        _check_number("duration", duration, 0.0, True, " s")
    _check_number("dpi", dpi, 0.0, True, "")
    formats = tuple(dict.fromkeys(formats))
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise AnimationError(f"format: expected {' or '.join(FORMATS)}, got "
                             f"{', '.join(bad) or 'none'}")
    out = Path(out)
    _check_output(out)
    notes = []
    if "mp4" in formats and ffmpeg_exe() is None:
        notes.append("no ffmpeg binary found (imageio-ffmpeg): wrote a GIF instead of the MP4")
        formats = tuple(dict.fromkeys(("gif",) + tuple(f for f in formats if f != "mp4")))

    start = time.perf_counter()
    times = animation_times(runs, fps, duration)
    scene = build_scene(runs, times, magnification, sensors)
    with style():
        fig = AnimationFigure(scene, dpi)
        writers: dict[str, Any] = {}
        try:
            for k in range(scene.frames):
                fig.show(k)
                rgba = fig.rgba()
                if not writers:
                    size = (rgba.shape[1], rgba.shape[0])
                    writers = {fmt: (_Mp4Writer(out.with_suffix(".mp4"), size, fps)
                                     if fmt == "mp4" else _GifWriter(out.with_suffix(".gif"), fps))
                               for fmt in formats}
                for w in writers.values():
                    w.add(rgba)
                if progress is not None:
                    progress(k + 1, scene.frames, f"t = {times[k]:.2f} s")
            videos = {fmt: w.close() for fmt, w in writers.items()}
        except BaseException:
            for w in writers.values():
                w.abort()
            raise
    poster_path = None
    if poster:
        poster_path = render_poster(runs, out.with_suffix(".png"), time=poster_time,
                                    magnification=magnification, sensors=sensors, dpi=dpi,
                                    stop=float(times[-1]))
    return AnimationResult(videos=videos, poster=poster_path, frames=scene.frames, fps=fps,
                           duration=float(times[-1] - times[0]), size=size,
                           render_time=time.perf_counter() - start, notes=tuple(notes))


def render_poster(runs: Sequence[Any], out: str | Path, *, time: float | None = None,
                  magnification: float = DEFAULT_MAGNIFICATION,
                  sensors: Sequence[str] = DEFAULT_SENSORS, dpi: float = DPI,
                  stop: float | None = None) -> Path:
    """Write one still frame of ``runs`` (as :func:`render_animation` draws them) as a PNG at
    ``out`` and return its path. ``time`` (s): the instant shown, by default the largest change
    of a rope reading from t = 0 in any run (up to ``stop`` s), where the deflection is most
    visible (:func:`repro.analysis.scene.peak_time`)."""
    _check_number("magnification", magnification, 0.0, False, "", MAX_MAGNIFICATION)
    _check_number("dpi", dpi, 0.0, True, "")
    out = Path(out)
    _check_output(out)
    when = peak_time(runs, stop) if time is None else float(time)
    _check_number("poster time", when, 0.0, False, " s")
    span = animation_times(runs, DEFAULT_FPS)[[0, -1]]
    span[1] = span[1] if stop is None else min(span[1], stop)
    scene = build_scene(runs, np.array([when]), magnification, sensors, span=tuple(span))
    with style():
        fig = AnimationFigure(scene, dpi)
        fig.show(0)
        return atomic_write_bytes(out, fig.png())
