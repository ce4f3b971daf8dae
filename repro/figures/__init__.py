"""Figures of the paper, redrawn from evaluated trajectories and stored runs (never simulating).

:mod:`repro.figures.style` pins the look (``figures/matplotlibrc``) and saves reproducibly;
one module per figure (:mod:`repro.figures.fig6`, ...).
"""
