"""Index maps into the data array of a sorted CSC matrix: entry positions and column-major gathers of dense blocks
(the per-stage blocks of :mod:`gpmpc.ocp.qp.hpipm_native`)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def _positions(M: sp.csc_matrix) -> dict:
    """{(row, col): data position} of a sorted CSC matrix."""
    cols = np.repeat(np.arange(M.shape[1]), np.diff(M.indptr))
    return dict(zip(zip(M.indices.tolist(), cols.tolist(), strict=True), range(M.nnz), strict=True))


def _block_gather(pos: dict, blocks, missing: int, symmetric: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Concatenated column-major gather indices (and signs) of dense blocks (field, rows, cols, sign) from a CSC
    data array; absent entries (and, with ``symmetric``, the lower triangle read from the upper) map to
    ``missing`` (the appended zero)."""
    idx, sign = [], []
    for _, rows, cols, sg in blocks:
        for c in cols:
            for r in rows:
                key = (min(r, c), max(r, c)) if symmetric else (r, c)
                idx.append(pos.get(key, missing))
                sign.append(sg)
    return np.asarray(idx, dtype=np.int64), np.asarray(sign, dtype=float)
