"""Type aliases of the public signatures. Only type checkers import this module (under
``TYPE_CHECKING``); at run time the annotations stay strings.

``Vector`` and ``Matrix`` let the overloads say "one record gives a float, a 2-D batch an
array": numpy >= 2.2 types ``np.zeros(n)`` as ``ndarray[tuple[int], ...]``; an array whose
shape the checker does not know (``np.asarray(x)``) matches the general overload, which
returns ``float | FloatArray``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
IntArray: TypeAlias = npt.NDArray[np.int64]
ArrayLike: TypeAlias = npt.ArrayLike

#: An array whose shape the checker does not know (``np.asarray(x)``) matches this 0-D type
#: too: the overloads list it first, returning Any, so that neither checker guesses "one
#: record" for a batch (pyright takes the first overload that matches; a real 0-D array is
#: refused at run time).
UnknownShape: TypeAlias = np.ndarray[tuple[()], np.dtype[Any]]
#: One record: a 1-D array or a flat sequence of numbers.
Vector: TypeAlias = np.ndarray[tuple[int], np.dtype[Any]] | Sequence[float]
#: R records, one per row.
Matrix: TypeAlias = np.ndarray[tuple[int, int], np.dtype[Any]] | Sequence[Sequence[float]]
#: A scalar or an array of interval times.
TauLike: TypeAlias = float | npt.ArrayLike

Method: TypeAlias = Literal["mean", "moving_average", "triangle", "parabolic", "blue"]
DataType: TypeAlias = Literal["freq", "phase"]
TauRule: TypeAlias = Literal["octave", "decade", "all"]
#: Averaging times of a deviation: a rule, or times in the unit of tau0.
Taus: TypeAlias = TauRule | Sequence[float] | npt.NDArray[Any] | float
#: A seed for numpy-style generators.
Seed: TypeAlias = int | None
