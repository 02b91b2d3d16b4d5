"""Simulated sessions: joint trajectories with exact derivatives and the sensors they produce.

- :mod:`.motions`: joint trajectories (rad, rad/s, rad/s²) and the task library.
- :mod:`.simulate`: hand poses and accelerometer readings (sensor frame, m/s²) from a trajectory.
"""
