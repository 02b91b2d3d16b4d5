"""Constrained least-squares refinement of the closed form (CasADi).

- :mod:`.symbolic`: CasADi expressions of the arm's kinematics built from the Pinocchio model.
- :mod:`.pointwise`: method ``refined``, one sample at a time.
- :mod:`.window`: method ``refined_window``, a moving horizon over the recording.
"""
