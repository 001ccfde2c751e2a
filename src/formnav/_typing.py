"""Array type aliases and the glossary of axis letters.

Axis letters used in every docstring shape:

``T``
    time samples of a run log;
``B``
    batch members (independent runs or sweep points);
``N``
    vehicles of one fleet.

Every per-vehicle array has shape ``(..., N)``; one run is a batch of one.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
IntArray: TypeAlias = npt.NDArray[np.int64]
BoolArray: TypeAlias = npt.NDArray[np.bool_]
ArrayOrFloat: TypeAlias = "float | FloatArray"
