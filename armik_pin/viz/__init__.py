"""Viewers and figures (meshcat, matplotlib)."""
