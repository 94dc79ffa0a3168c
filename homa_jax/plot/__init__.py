"""Figures (matplotlib edge, not jitted): 3D orbits, ground tracks, state and element histories, anomalies.

Every function returns the matplotlib Figure and, given `path`, saves it (PNG by default, by suffix).
"""
from .figures import (
    plot_anomalies as plot_anomalies,
    plot_element_history as plot_element_history,
    plot_ground_track as plot_ground_track,
    plot_orbit_3d as plot_orbit_3d,
    plot_state_history as plot_state_history,
    save as save,
)
