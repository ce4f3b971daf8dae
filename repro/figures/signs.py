"""Evidence figure of the sign identification (repro identify-signs): responses to the pulses."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from repro.control.nn_damper import DAMPED_JOINTS  # noqa: E402
from repro.fileio import atomic_write  # noqa: E402
from repro.identify.signs import SignIdentification  # noqa: E402

_LABELS = (("gamma", "mm"), ("alpha", "mrad"), ("beta", "mrad"))


def plot_sign_identification(ident: SignIdentification, path: str | Path) -> Path:
    """Deflection changes after a pulse on joints 2 and 3, the read instant marked."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 3, figsize=(9, 4.5), sharex=True, constrained_layout=True)
    for row, j in enumerate(DAMPED_JOINTS):
        for col, (name, unit) in enumerate(_LABELS):
            ax = axes[row, col]
            y = 1e3 * ident.delta[j, :, col]
            ax.plot(ident.t, y, lw=1.0)
            ax.axvline(ident.read_time, color="k", ls=":", lw=0.8)
            ax.axvspan(0, ident.pulse_time, color="0.9")
            sign = int(ident.matrix[j, col])
            ax.set_title(f"pulse on joint {j + 1} ({ident.pulse_torque[j]:.1f} N m): "
                         f"{name}, sign {sign:+d}", fontsize=8)
            ax.set_ylabel(f"change of {name} ({unit})")
            ax.grid(alpha=0.4)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Sign identification (eq. 14): the deflections' change after a torque pulse "
                 "on joint 2 (top) and joint 3 (bottom); the sign is read at the dotted line",
                 fontsize=9)
    handles = [Line2D([], [], lw=1.0, color="C0", label="change of the deflection"),
               Patch(color="0.9", label=f"pulse, 0-{ident.pulse_time * 1e3:.3g} ms"),
               Line2D([], [], color="k", ls=":", lw=0.8,
                      label=f"read instant, t = {ident.read_time * 1e3:.3g} ms: the sign of "
                            "the change")]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, -0.06))
    try:  # atomically: an unwritable or full disk leaves no partial PNG
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=120,
                                                 metadata={"Software": None},
                                                 bbox_inches="tight"))
    finally:
        plt.close(fig)
    return path
