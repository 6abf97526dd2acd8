"""A helper for code written against an array module `xp` (numpy or jax.numpy)."""

from __future__ import annotations

import numpy as np


def set_rows(xp, base, ids, vals):
    """base with rows `ids` replaced by `vals` (a copy for numpy, `.at[].set` for jax)."""
    if xp is np:
        out = np.array(base, copy=True)
        out[ids] = vals
        return out
    return base.at[ids].set(vals)
