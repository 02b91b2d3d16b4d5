"""Optical motion capture → :class:`~armik_pin.io.recording.Recording`.

- :mod:`.c3d`, :mod:`.trc`: reading marker files (C3D with ``ezc3d``, OpenSim TRC).
- :mod:`.markers`: marker maps (TOML) and the anatomical landmarks they define.
- :mod:`.functional`, :mod:`.joint_centres`: functional joint centres, incomplete marker sets.
- :mod:`.joint_ranges`: joint ranges of a measured reference (one decomposition, with continuity).
- :mod:`.importer`: ``import-c3d``: markers → reference angles, hand pose and synthesised accelerometers.
"""
