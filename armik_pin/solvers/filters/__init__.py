"""Filters over the closed form and over the full model.

- :mod:`.kalman`: the paper's Kalman filter on the closed-form angles (method ``kalman``).
- :mod:`.smoother`: Rauch–Tung–Striebel smoother over it (method ``smoother``).
- :mod:`.mirror`: which elbow candidate the accelerometers' transverse axes favour.
- :mod:`.noise_level`: the measurements' white-noise level from their fourth differences.
- :mod:`.ekf`: extended Kalman filter on the full Pinocchio model (method ``ekf``).
"""
