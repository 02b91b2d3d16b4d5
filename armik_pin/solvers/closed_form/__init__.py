"""The closed form of Mihelj & Munih for any S-R-S arm (method ``analytic``, the paper's) and its kernels.

Modules, in the order the data flows through them:

- :mod:`.swivel`: the arm's constants (:class:`~.swivel.Geometry`), the backends, the wrist, the swivel circle and the two elbow candidates.
- :mod:`.height`: the elbow height from the two upper-arm accelerometers and its noise gain.
- :mod:`.euler`: three-axis rotation groups (shoulder, wrist): both angle triples of a rotation.
- :mod:`.bend`: the seven angles for one elbow direction and bend (:class:`~.bend.BendSolution`).
- :mod:`.branch`: the discrete choices (solution by limits then reference, candidate by continuity), each rule once.
- :mod:`.flags`: the per-sample flag bits and the one flags → status table.
- :mod:`.sample`: one whole sample on plain floats (circle, candidate, angles).
- :mod:`.state`: the streaming state as one float vector (what the compiled kernels carry on).
- :mod:`.streaming`: :class:`~.streaming.AnalyticEstimator`, one sample at a time with state.
- :mod:`.hinted`: the CasADi backend and the step kernels built from the same formulas (compiled through CasADi).
- :mod:`.compiled`: the kernels' zero-copy buffers and the C loop over samples the batch runs.
- :mod:`.labels`: the batch's one sequential phase, the chosen candidate of every sample of a block in order.
- :mod:`.batch`: a whole recording, through the compiled loop or vectorised over samples with numpy.
- :mod:`.known_elbow`: the angles for a known elbow point or swivel direction.
- :mod:`.analytic`: the method's entry (``estimate``, ``AnalyticEstimator`` and the public functions).
"""
