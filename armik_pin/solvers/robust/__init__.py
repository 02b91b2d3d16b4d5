"""The default method ``robust``: the swivel angle tracked on the whole circle with every accelerometer axis.

- :mod:`.grid`: kernels: the accelerometers predicted for every swivel angle.
- :mod:`.offline`: the whole recording: global stage over the hypotheses, then the trajectory.
- :mod:`.path`: Gauss–Newton on the whole swivel trajectory.
- :mod:`.streaming`: one sample at a time (:class:`~armik_pin.solvers.robust.streaming.RobustEstimator`).
- :mod:`.compiled`: the streaming step's arithmetic compiled to machine code.
"""
