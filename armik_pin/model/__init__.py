"""The arm model and what describes a set-up (positions in the model's base frame, SI units).

- :mod:`.arm`: :class:`~armik_pin.model.arm.ArmModel`, a 7-joint S-R-S arm loaded into Pinocchio.
- :mod:`.setup`: the set-up file (TOML): which URDF, where the accelerometers are, the device.
- :mod:`.device`: the robot or exoskeleton that holds the hand (its URDF and encoders).
- :mod:`.anthropometry`: anthropometric segment lengths and the URDF generator.
- :mod:`.noise`: noise models (presets) of the accelerometers and of the hand-pose source.
- :mod:`.packages`: where ``package://`` URIs point; :mod:`.body_shapes`: the shipped arm's visuals.
"""
