"""Exports for the field's tools: a run as MCAP (Foxglove, PlotJuggler), the machine as URDF."""
