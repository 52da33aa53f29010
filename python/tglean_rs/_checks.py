"""Argument checks shared by the Python wrappers that convert arrays themselves before the
bindings see them (whose own checks, in ``rust/py/convert.rs``, would then see only floats)."""

from __future__ import annotations

import numpy as np

#: What numpy would bend into a float without a word: parse it, drop its imaginary part, or
#: turn it into NaN.
_BENT = (str, bytes, complex, np.complexfloating, type(None))


def real_array(name: str, value) -> np.ndarray:
    """``value`` as a float64 array; a TypeError naming ``name`` for what numpy would bend:
    a bool (taken as 0 or 1), a string ("0.5" parsed), a complex (its imaginary part dropped),
    None (NaN), or a masked array with masked values (read as data)."""
    if isinstance(value, np.ma.MaskedArray) and np.ma.is_masked(value):
        raise TypeError(f"{name}: a masked array with masked values is not read with its mask; fill them first")
    entries = np.asarray(value, dtype=object).ravel()  # before numpy casts a bool beside a float
    if any(isinstance(v, (bool, np.bool_)) for v in entries):
        raise TypeError(f"{name}: want numbers, not bools")
    bent = next((v for v in entries if isinstance(v, _BENT)), None)
    if bent is not None:
        raise TypeError(f"{name}: want real numbers, got {bent!r} in it")
    return np.asarray(value, dtype=np.float64)
