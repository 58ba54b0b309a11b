"""companion: smooth, sensor-aware MAVLink missions for fixed-wing MAVs (Hota & Ghose 2017)."""

__version__ = "0.1.0"
