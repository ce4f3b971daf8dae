"""The live view of a real-time run: the rope sensors' traces drawn as they arrive (issue 27).

A program of its own, ``python -m repro.figures.live``, so drawing never delays the plant's
releases: the plant side writes one line per sample on the program's stdin,
``t m1 m2 m3 miss`` (s, m, m, m, 0/1), and drops lines the viewer is too slow to take. The
window redraws at most ``REDRAW_RATE`` times a second and shows the last ``WINDOW`` seconds;
``--out FILE.png`` draws off-screen (Agg) and saves the last frame instead (for the tests).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable
from pathlib import Path

#: Redraws per second of the live window (a redraw costs milliseconds; the sensors are 64 Hz).
REDRAW_RATE = 10.0
#: s of run time the window shows.
WINDOW = 8.0


def parse_line(line: str) -> tuple[float, float, float, float, float] | None:
    """``t m1 m2 m3 miss`` as floats, or None for a line that is not one."""
    parts = line.split()
    if len(parts) != 5:
        return None
    try:
        t, m1, m2, m3, miss = (float(p) for p in parts)
    except ValueError:
        return None
    return t, m1, m2, m3, miss


def draw(lines: Iterable[str], out: Path | None = None) -> int:
    """Draw the samples of ``lines`` as they come; returns how many were drawn. With ``out``
    the figure is drawn off-screen and saved there at the end."""
    import matplotlib

    if out is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 4.5))
    traces = [axes[i].plot([], [], lw=1.0)[0] for i in range(2)]
    misses = axes[1].plot([], [], "rx", ms=4, label="deadline missed")[0]
    for ax, name in zip(axes, ("m2", "m3"), strict=True):
        ax.set_ylabel(f"{name} (mm)")
        ax.grid(True, alpha=0.3)
    axes[1].set_xlabel("t (s)")
    axes[1].legend(loc="upper right", fontsize=8)
    fig.suptitle("repro realtime: rope sensors 2 and 3, live")
    if out is None:
        plt.show(block=False)
    t_, m2, m3, miss_t, miss_v = [], [], [], [], []
    last = 0.0
    n = 0

    def redraw() -> None:
        traces[0].set_data(t_, m2)
        traces[1].set_data(t_, m3)
        misses.set_data(miss_t, miss_v)
        for ax in axes:
            ax.relim()
            ax.autoscale_view()
        if t_:
            axes[0].set_xlim(max(0.0, t_[-1] - WINDOW), max(WINDOW, t_[-1]))
        fig.canvas.draw_idle()
        fig.canvas.flush_events()

    for line in lines:
        row = parse_line(line)
        if row is None:
            continue
        n += 1
        t_.append(row[0])
        m2.append(row[2] * 1e3)
        m3.append(row[3] * 1e3)
        if row[4]:
            miss_t.append(row[0])
            miss_v.append(row[3] * 1e3)
        now = time.monotonic()
        if out is None and now - last >= 1.0 / REDRAW_RATE:
            last = now
            redraw()
    redraw()
    if out is not None:  # through the checked writer: a regular file, links written through
        from repro.fileio import atomic_write

        atomic_write(out, lambda f: fig.savefig(f, format=out.suffix.lstrip(".") or "png"))
    else:
        plt.show()  # the run is over: the window stays until closed
    plt.close(fig)
    return n


def main(argv: list[str]) -> None:
    """``python -m repro.figures.live [--out FILE.png]``: draw the lines of stdin."""
    out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else None
    draw(sys.stdin, out)


if __name__ == "__main__":
    main(sys.argv[1:])
