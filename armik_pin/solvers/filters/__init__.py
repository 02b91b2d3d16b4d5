"""Filters over the closed form and over the full model (methods ``kalman``, ``smoother``, ``ekf``).

- :mod:`.kalman`: the paper's Kalman filter on the closed-form angles (method ``kalman``): streaming and batch.
- :mod:`.smoother`: Rauch–Tung–Striebel smoother over it (method ``smoother``).
- :mod:`.joint_kf`: the seven joint filters' Kalman algebra, written once and compiled (CasADi).
- :mod:`.noise_model`: sensor noise per sample and the closed form's angle covariance it gives.
- :mod:`.motion`: the motion prior (minimum-jerk density, integrator matrices) and the time base.
- :mod:`.mirror`: which elbow candidate the accelerometers' transverse axes favour.
- :mod:`.noise_level`: the measurements' white-noise level from their fourth differences.
- :mod:`.ekf`: extended Kalman filter on the full Pinocchio model (method ``ekf``).
- :mod:`.ekf_model`: the EKF's measurement model (hand pose, accelerometers) and its Jacobians.
- :mod:`.ekf_noise`: the EKF's measurement noise, adapted to the data, and its warning.
- :mod:`.ekf_reacquire`: the EKF's divergence check and the hypothesis it restarts at.
"""
