"""Simulated sessions: joint trajectories with exact derivatives and the sensors they produce.

- :mod:`.motions`: trajectory primitives (minimum-jerk segments, circles, via-points; rad, rad/s, rad/s²).
- :mod:`.tasks`: the task library (:data:`~armik_pin.sim.tasks.TASKS`): named motions built from them.
- :mod:`.simulate`: hand poses and accelerometer readings (sensor frame, m/s²) from a trajectory.
"""
