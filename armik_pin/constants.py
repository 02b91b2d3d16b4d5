"""Physical constants used across the package (SI units), each defined once.

- :data:`STANDARD_GRAVITY`: the unit "g" of accelerometer datasheets (noise
  densities in µg/√Hz, bias in mg, ranges in ±g).
- :data:`GRAVITY` and :data:`DEFAULT_GRAVITY`: the gravity of an arm model
  when its setup gives none, and of the motion-capture import.
"""

from __future__ import annotations

#: Standard gravity [m/s²] (CGPM 1901): the "g" of datasheet units. Used only
#: to convert accelerometer specifications (µg/√Hz, mg, ±g) into m/s².
STANDARD_GRAVITY = 9.80665

#: Magnitude [m/s²] of the default model gravity. It is not
#: :data:`STANDARD_GRAVITY`: it is the value the shipped arm, the setup files
#: (``gravity = [0.0, 0.0, -9.81]``) and the imported C3D recordings have always
#: used (local gravity lies between 9.78 and 9.83 m/s², so neither is more
#: exact for an unknown lab); changing it would change every simulated and
#: imported reading. A set-up gives its own with ``[model] gravity``.
GRAVITY = 9.81

#: Default gravity vector [m/s²] in the model's base frame: ``-z`` (z up).
DEFAULT_GRAVITY = (0.0, 0.0, -GRAVITY)
