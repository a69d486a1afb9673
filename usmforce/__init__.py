"""usmforce: FMI co-simulation of robust force-tracking impedance control (Liang et al., IROS 2020)."""
__version__ = "0.1.0"
