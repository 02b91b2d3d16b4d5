"""Optical motion capture → :class:`~armik_pin.io.recording.Recording`.

- :mod:`.c3d`, :mod:`.trc`: reading marker files (C3D with ``ezc3d`` in a guarded child process, OpenSim TRC).
- :mod:`.markers`: marker maps (TOML): which labels give which landmark.
- :mod:`.segments`: segment frames from markers (ISB thorax, hand, rigid clusters by Kabsch/SVD).
- :mod:`.landmarks`: the anatomical landmarks of a trial in the base frame (elbow, wrist, hand frame).
- :mod:`.functional`, :mod:`.joint_centres`: functional joint centres (sphere fit, SCoRE, hinge), incomplete marker sets.
- :mod:`.joint_ranges`: joint ranges of a measured reference (one decomposition, with continuity; limits widened).
- :mod:`.synthesis`: accelerometer readings synthesised from the measured upper-arm motion.
- :mod:`.importer`: ``import-c3d``: markers → reference angles, hand pose and synthesised accelerometers.
- :mod:`.report`: the lines of the import report and its warnings.
"""
