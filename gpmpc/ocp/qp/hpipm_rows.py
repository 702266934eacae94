"""Row classification of the generic QP for HPIPM's OCP form (:mod:`gpmpc.ocp.qp.hpipm_`): box rows (one entry),
dynamics ("gap") rows coupling stage i to one component of x_{i+1}, and general rows of one stage."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from gpmpc.errors import SolverError


def classify_rows(Ar: sp.csr_matrix, stage: np.ndarray, is_x: np.ndarray, comp: np.ndarray, N: int, nx: int) -> tuple:
    """Split the rows of the constraint matrix Ar (CSR) by kind, given per generic variable its stage, whether it is a
    state and its component within its stage block; raise SolverError for rows of no kind.

    Returns (bound_rows, bvar, gen_rows, gen_stage, gap_rows, gap_key, gap_next): the box rows and their variables,
    the general rows and their stage, the dynamics rows, their (stage, component) key of x_{i+1} and the column of
    that x_{i+1} entry."""
    counts = np.diff(Ar.indptr)
    bound_rows = np.flatnonzero(counts == 1)
    multi = np.flatnonzero(counts > 1)
    row_stages = [stage[Ar.indices[Ar.indptr[r] : Ar.indptr[r + 1]]] for r in multi]
    row_stage_min = np.array([st.min() for st in row_stages], dtype=np.int64)
    row_stage_max = np.array([st.max() for st in row_stages], dtype=np.int64)
    local = row_stage_min == row_stage_max
    gen_rows, gen_stage = multi[local], row_stage_min[local]  # general constraints of one stage
    gap_rows = multi[~local]
    if np.any(counts == 0):
        raise SolverError("hpipm", "empty constraint rows", "drop rows without entries")
    bvar = Ar.indices[Ar.indptr[bound_rows]]
    if np.unique(bvar).size != bvar.size:
        raise SolverError("hpipm", "several bound rows on one variable", "merge them into one box row")
    # dynamics rows: the variable of the highest stage must be one x_{i+1} component
    gap_key = np.empty(gap_rows.size, dtype=np.int64)  # (stage, component) key
    gap_next = np.empty(gap_rows.size, dtype=np.int64)  # column of the x_{i+1} entry
    for k, r in enumerate(gap_rows):
        cols = Ar.indices[Ar.indptr[r] : Ar.indptr[r + 1]]
        st = stage[cols]
        top = st.max()
        nxt = cols[(st == top) & is_x[cols]]
        if (
            top < 1
            or nxt.size != 1
            or np.any(st[st != top] != top - 1)
            or np.any((st == top) & ~is_x[cols] | ((st == top) & (cols != nxt[0])))
        ):
            raise SolverError(
                "hpipm",
                f"constraint row {r} is neither a box, a one-stage nor a dynamics row",
                "HPIPM needs rows x_{i+1} - A_i x_i - B_i u_i = c_i, box rows and rows of one stage",
            )
        gap_next[k] = nxt[0]
        gap_key[k] = (top - 1) * nx + comp[nxt[0]]
    if np.unique(gap_key).size != N * nx or gap_rows.size != N * nx:
        raise SolverError(
            "hpipm", "dynamics rows do not define every next state exactly once", "give nx dynamics rows per stage"
        )
    return bound_rows, bvar, gen_rows, gen_stage, gap_rows, gap_key, gap_next
