"""The real-time loop's limits (issue 27, :mod:`repro.loop.realtime`): its deadline, when a
controller is lost, how long the safe torque holds and when a run is degraded. A module of
their own without imports, so that ``repro realtime --help`` states them without loading the
plant."""

from __future__ import annotations

#: Fraction of the sample period Ts after a sample's release by which its torque must arrive.
#: The rest of the period (25 %, 3.9 ms at 64 Hz) is the plant's: it integrates the step in
#: about 0.2 ms here, so the margin covers a loaded two-core machine's scheduling delays.
DEADLINE_FRACTION = 0.75
#: Consecutive samples without any message from the controller after which it is lost (the
#: issue's "within two samples"); a controller whose process has ended is lost at once.
LOST_AFTER_SAMPLES = 2
#: s (simulated) a controller whose process is still running may be silent before it is lost:
#: the period of the platform's lowest mode (2.5 Hz, trajectories.shaper_frequencies), a whole
#: oscillation with the torque held; shorter silences are late samples (misses, the hold),
#: which the degraded status already reports past a quarter of the shortest period in a row.
#: A process that ended or is stopped is lost after LOST_AFTER_SAMPLES, as before.
ALIVE_SILENCE_LIMIT = 0.4
#: s the plant runs on under the safe torque after the controller is lost (or to the run's
#: end), so the record shows what the arm does while the fault is handled; then the run ends.
SAFE_STOP_TIME = 0.5
#: Share of a run's samples whose torque may miss its deadline before the run is "degraded"
#: (issue 33 item 1's example): even if every held sample lost its damping outright, 1 % of
#: the samples moves a vibration reading by less than the contest's seed spread of a reading
#: (about 2-4 %, issue 32), so below it a run still measures the damper, above it the machine.
DEGRADED_MISS_SHARE = 0.01
