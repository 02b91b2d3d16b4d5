"""The default method ``robust``: the swivel angle tracked on the whole circle with every accelerometer axis.

- :mod:`.options`: the method's options (:class:`~armik_pin.solvers.robust.options.RobustOptions`) and tuning constants.
- :mod:`.grid`: kernels: the accelerometers predicted for every swivel angle, derivative fits.
- :mod:`.track`: a recording's swivel-independent terms and the derivative-window fits.
- :mod:`.holes`: short holes of missing samples, bridged for the track (the hand pose interpolated).
- :mod:`.global_stage`: every swivel angle in play, blocks linked by Viterbi; the joint-limit prior.
- :mod:`.smoothing`: the local stage: per-sample measurements near the path, smoothed.
- :mod:`.path`: Gauss–Newton on the whole swivel trajectory with the swivel's own motion.
- :mod:`.offline`: method ``robust`` on a whole recording (:func:`~armik_pin.solvers.robust.offline.estimate`).
- :mod:`.streaming`: one sample at a time (:class:`~armik_pin.solvers.robust.streaming.RobustEstimator`).
- :mod:`.swivel_filter`: the streaming form's filter on the swivel and its rate, with a fixed-lag smoother.
- :mod:`.kernel_io`: the compiled kernels' input and output layouts, by name.
- :mod:`.compiled`: the streaming step's arithmetic compiled to machine code.
"""
