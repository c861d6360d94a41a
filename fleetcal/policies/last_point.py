"""A one-entry memo keyed by the solver's point.

scipy's least_squares evaluates the residuals at a trial point and, when it accepts the step,
the Jacobian at that same point; both start from the kinematic chain there. Keeping the last
point's chain walks it once per accepted step instead of twice (the same values, so the same
bits).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")


class LastPoint(Generic[T]):
    """compute(z), remembered for the last z (compared by its bytes)."""

    def __init__(self, compute: Callable[[np.ndarray], T]) -> None:
        self._compute = compute
        self._key: bytes | None = None
        self._value: T | None = None

    def __call__(self, z: np.ndarray) -> T:
        key = np.ascontiguousarray(z, dtype=float).tobytes()
        if key != self._key:
            self._value = self._compute(z)
            self._key = key
        return self._value  # type: ignore[return-value]
