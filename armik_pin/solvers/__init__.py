"""Estimators: each method of :func:`armik_pin.estimate` is implemented by one module here.

- :mod:`.closed_form`: the paper's closed form (``analytic``).
- :mod:`.filters`: ``kalman``, ``smoother`` (the paper's filter) and ``ekf``.
- :mod:`.refine`: ``refined``, ``refined_window`` (CasADi least squares).
- :mod:`.robust`: the default, ``robust``.
- :mod:`.options`: the options each method declares; :mod:`.jit`: machine code for CasADi functions.
"""
