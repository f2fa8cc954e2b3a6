"""The array types of aptmd's signatures: what the values are, not just that they are arrays.

Signals, times and states are float64 (SI units, named in the parameters); modal quantities and
frequency responses are complex128; sample indices are int64 and masks are bool.
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

FloatArray: TypeAlias = NDArray[np.float64]
ComplexArray: TypeAlias = NDArray[np.complex128]
IntArray: TypeAlias = NDArray[np.int64]
BoolArray: TypeAlias = NDArray[np.bool_]
AnyArray: TypeAlias = NDArray[Any]  # an input taken as it comes (converted before use)
