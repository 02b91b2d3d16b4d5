"""The arm model and what describes a set-up (positions in the model's base frame, SI units).

- :mod:`.arm`: :class:`~armik_pin.model.arm.ArmModel`, a 7-joint S-R-S arm loaded into Pinocchio.
- :mod:`.srs`: which seven joints, the S-R-S structure checks and the segment geometry.
- :mod:`.sensors`: accelerometer placements and the geometry the model derives for them.
- :mod:`.urdf`: URDF text into Pinocchio (urdfdom's reasons kept), locked joints, xyz/rpy placements.
- :mod:`.setup_schema`: the setup file (TOML) format, parsed and checked (nothing built).
- :mod:`.setup`: :class:`~armik_pin.model.setup.Setup`: the parsed file with its builders (arm, device, recordings).
- :mod:`.device`: the robot or exoskeleton that holds the hand (its URDF and encoders).
- :mod:`.anthropometry`: anthropometric segment lengths and the URDF generator.
- :mod:`.noise`: noise models (presets) of the accelerometers and of the hand-pose source.
- :mod:`.packages`: where ``package://`` URIs point; :mod:`.body_shapes`: the shipped arm's visuals;
  :mod:`.meshes`: a URDF's meshes resolved and decimated (what the viewers load).
"""
