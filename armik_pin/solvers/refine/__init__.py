"""Constrained least-squares refinement of the closed form (CasADi): methods ``refined`` and ``refined_window``.

- :mod:`.symbolic`: CasADi expressions of the arm's kinematics built from the Pinocchio model.
- :mod:`.problem`: the per-sample least-squares problem: residuals, weights, the elbow-height band, parameters.
- :mod:`.sqp`: the solver: one damped SQP iteration as a CasADi function, the loop that runs it (zero-copy).
- :mod:`.pointwise`: method ``refined``, one sample at a time (batch and :class:`RefinedEstimator`).
- :mod:`.window`: method ``refined_window``, a moving horizon over the recording (IPOPT).
"""
