"""The bounds that keep a run finite and meaningful (a mistyped value must be an error, not a
run that never ends): each far outside any sensible setting, with its reason. A module of
their own without imports, so that the command line states them (``repro simulate --help``
prints the duration's range) without loading numpy and the parameter classes;
:mod:`repro.model.params` checks every parameter against them."""

from __future__ import annotations

#: s. Longest simulated time of a run, trajectory phase or benchmark: ten minutes, 75 times the
#: longest experiment (8 s); at the loop's ~100x real time still seconds of computing. Longer is
#: a typo (ms for s) or a run without end.
MAX_DURATION = 600.0
#: Hz. Controller sampling rates allowed, within a factor 8 / 16 of the paper's 64 Hz (section
#: IV.B): below 8 Hz the platform's 2.5-3.9 Hz modes (repro plant) are beyond the Nyquist rate and
#: the dampers cannot see them; above 1024 Hz the controller is no longer the paper's.
SAMPLE_RATE_RANGE = (8.0, 1024.0)
#: Integrator steps per sample allowed: 256 per 64 Hz sample is h = 61 us, the finest step the
#: tests' reference solutions use; the convergence study (repro bench) needs 4.
MAX_SUBSTEPS = 256
#: Largest seed: numpy's legacy seed range (RandomState: 0 .. 2**32 - 1), which every generator
#: here also accepts.
MAX_SEED = 2**32 - 1
#: Samples per layout of the placement Monte Carlo: 50 times the default 20000 (relative standard
#: error 0.07 %); more only costs memory (3 x 8 bytes per sample and layout).
MAX_PLACEMENT_SAMPLES = 1_000_000
#: Hidden neurons of the NN damper: the paper has 6; 1000 is far beyond any use and keeps the
#: per-sample update (weights ~ 20 x hidden) small against the 15.6 ms sample.
MAX_HIDDEN = 1000
#: Moves of the benchmark motion: the default is 4; more than 1000 moves do not fit in
#: MAX_DURATION at any sensible move time.
MAX_MOVES = 1000
#: kg. Largest mass of the platform, a link or the pedestal: 10 t, 180 times the whole
#: 54 kg PUMA (the platform carrying it is about 30 kg); a platform of 10 t on the base
#: springs already sags 2 m. Far beyond (1e14 kg and more) the closed loop's rest state is
#: lost in rounding (a singular Newton step) instead of being a result.
MAX_MASS = 1.0e4
#: kg m^2. Largest principal inertia of the platform, a link or the pedestal: that of MAX_MASS
#: spread over a 1 m radius.
MAX_INERTIA = 1.0e4
