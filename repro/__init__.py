"""repro: simulation reproduction of Bassan, Talebi, Patel & Moallem, "Real-Time Vibration
Control of an Industrial Manipulator Mounted on a Compliant Base"."""

__version__ = "0.1.0"
