"""The closed-form estimator (method ``analytic``, the paper's) and its kernels.

- :mod:`.swivel`: the swivel circle of an S-R-S arm and the elbow on it at a measured height.
- :mod:`.analytic`: elbow height from the radial accelerations, the elbow candidates, the angles.
- :mod:`.hinted`: the hinted closed form compiled to machine code (the filters' hot path).
"""
