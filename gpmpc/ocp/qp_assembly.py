"""Assembly of the structured RTI QP from the OCP: the vectors q, l, u with their per-stage views, the fixed-sparsity
constraint matrix A and Hessian P, and the index maps prepare() writes the stage data through.

Around the (shifted) previous solution (xb, ub) the dynamics are linearised (eq. 3.13) as

    x_{i+1} = A_i x_i + B_i u_i + c_i,   c_i = F(xb_i, ub_i) - A_i xb_i - B_i ub_i,

and the least-squares cost gives the Gauss-Newton Hessian (eq. 3.15). Row and variable layout:
:mod:`gpmpc.ocp.qp_layout`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from gpmpc.errors import SolverError
from gpmpc.ocp.problem import OCP
from gpmpc.ocp.qp_layout import QPLayout


@dataclass
class QPVectors:
    """q, l, u of the QP and numpy views on their stage blocks (written in place by prepare() and feedback());
    the unshrunk x box, the margin caps and the path-constraint bounds."""

    q: np.ndarray
    l: np.ndarray
    u: np.ndarray
    qx: np.ndarray  # (N, nx) gradient of x_0..x_{N-1}
    qN: np.ndarray  # (nx,) gradient of x_N
    qu: np.ndarray  # (N, nu) gradient of the inputs
    l_dyn: np.ndarray  # c_0..c_{N-1} (lower = upper of the dynamics rows)
    u_dyn: np.ndarray
    l_xb: np.ndarray  # (N, nx) x box of stages 1..N (soft: x + s >= lo)
    u_xb: np.ndarray  # (N, nx) (soft: x - s <= hi)
    xmin: np.ndarray  # (N, nx) unshrunk box
    xmax: np.ndarray
    margin_cap: np.ndarray  # (N+1, nx) largest margin: margin_cap of the box half-width
    l_h: np.ndarray | None = None  # (N, nh) path rows (soft: h + s >= lo)
    u_h: np.ndarray | None = None  # (N, nh) (soft: h - s <= hi)
    hlo: np.ndarray | None = None
    hhi: np.ndarray | None = None


def qp_vectors(ocp: OCP, L: QPLayout) -> QPVectors:
    """The QP vectors with every constant entry set: box bounds, x0 rows (zero until feedback()), slack rows and the
    linear slack penalties (5.17)."""
    N, nx, m = L.N, L.nx, L.m
    r_xb, r_ub, r_xu, nS = L.r_xb, L.r_ub, L.r_xu, L.nS
    q = np.zeros(L.n)
    lo, hi = np.empty(m), np.empty(m)
    V = QPVectors(
        q=q,
        l=lo,
        u=hi,
        qx=q[: N * nx].reshape(N, nx),
        qN=q[N * nx : L.nX],
        qu=q[L.nX : L.nX + L.nU].reshape(N, L.nu),
        l_dyn=lo[nx:r_xb],
        u_dyn=hi[nx:r_xb],
        l_xb=lo[r_xb:r_ub].reshape(N, nx),
        u_xb=hi[r_xb:r_ub].reshape(N, nx),
        xmin=np.tile(ocp.x_min, (N, 1)),
        xmax=np.tile(ocp.x_max, (N, 1)),
        margin_cap=np.tile(ocp.margin_cap * 0.5 * (ocp.x_max - ocp.x_min), (N + 1, 1)),
    )
    if nS:  # soft: x + s >= lo (block r_xb), x - s <= hi (block r_xu), s >= 0
        hi[r_xb:r_ub] = np.inf
        V.u_xb = hi[r_xu : r_xu + nS].reshape(N, nx)
        lo[r_xu : r_xu + nS] = -np.inf
        lo[r_xu + nS : L.m_box] = 0.0
        hi[r_xu + nS : L.m_box] = np.inf
        q[L.nX + L.nU : L.nX + L.nU + nS] = ocp.slack_penalties()[0].ravel()  # linear penalty (5.17)
    lo[r_ub:r_xu] = np.tile(ocp.u_min, N)
    hi[r_ub:r_xu] = np.tile(ocp.u_max, N)
    V.l_xb[:] = V.xmin
    V.u_xb[:] = V.xmax
    lo[:nx] = 0.0
    hi[:nx] = 0.0
    _path_vectors(ocp, L, V)
    return V


def _path_vectors(ocp: OCP, L: QPLayout, V: QPVectors) -> None:
    """Constant parts of the path-constraint rows and the soft-constraint slack cost (5.17)."""
    nh, N = L.nh, L.N
    if not nh:
        return
    r0, nSh = L.m_box, L.nSh
    V.l_h = V.l[r0 : r0 + N * nh].reshape(N, nh)  # hard: both bounds; soft: h + s >= lo
    V.u_h = V.u[r0 : r0 + N * nh].reshape(N, nh)
    V.hlo, V.hhi = ocp.h_min, ocp.h_max
    if nSh:
        r1 = r0 + N * nh  # h - s <= hi rows, then s >= 0 rows
        V.u_h[:] = np.inf
        V.l[r1 : r1 + nSh] = -np.inf
        V.u_h = V.u[r1 : r1 + nSh].reshape(N, nh)
        V.l[r1 + nSh :] = 0.0
        V.u[r1 + nSh :] = np.inf
        V.q[L.n - nSh :] = ocp.h_slack_penalties()[0].ravel()  # linear penalty (5.17)


def stage_hessian(ocp: OCP, L: QPLayout) -> sp.csc_matrix:
    """Upper triangle (sorted CSC) of the constant cost Hessian (3.15): Q per stage, P, R per stage, slack weights."""
    N = L.N
    blocks = [ocp.Q_stage] * N + [ocp.P] + [ocp.R_stage] * N
    if L.nS:
        blocks += [np.diag(row) for row in ocp.slack_penalties()[1]]  # quadratic slack penalty (5.17), per stage
    if L.nSh:
        blocks += [np.diag(row) for row in ocp.h_slack_penalties()[1]]
    P_qp = sp.block_diag(blocks, format="csc")
    P_qp = sp.csc_matrix(sp.triu(P_qp, format="csc"))
    P_qp.sort_indices()
    return P_qp


@dataclass
class GaussNewtonMap:
    """Hessian pattern with the residual blocks and the maps prepare() adds the Gauss-Newton blocks through:
    P.data[pos] = base + H_out[src]; rows/cols are the QP entries of the residual blocks."""

    P: sp.csc_matrix
    rows: np.ndarray
    cols: np.ndarray
    pos: np.ndarray
    src: np.ndarray
    base: np.ndarray


def gauss_newton_pattern(P_base: sp.csc_matrix, L: QPLayout, stage: bool, terminal: bool) -> GaussNewtonMap:
    """Hessian pattern with dense (x_i, u_i) stage blocks for a stage residual and a dense x_N block for a terminal
    residual, and the index maps of prepare()."""
    N, nx, nu, nX = L.N, L.nx, L.nu, L.nX
    nz = nx + nu
    rows_l, cols_l, src_l = [], [], []
    if stage:
        r, c = np.triu_indices(nz)  # local upper triangle of a stage block
        i = np.repeat(np.arange(N), r.size)
        rr, cc = np.tile(r, N), np.tile(c, N)
        rows_l.append(np.where(rr < nx, i * nx + rr, nX + i * nu + (rr - nx)))
        cols_l.append(np.where(cc < nx, i * nx + cc, nX + i * nu + (cc - nx)))
        src_l.append((i * nz + cc) * nz + rr)  # entry (rr, i nz + cc) of the dense H output
    if terminal:
        r, c = np.triu_indices(nx)
        rows_l.append(N * nx + r)
        cols_l.append(N * nx + c)
        src_l.append(nz * nz * N + c * nx + r)  # entry (r, c) of H_N (column-major)
    rows, cols = np.concatenate(rows_l), np.concatenate(cols_l)
    b = P_base.tocoo()
    # union pattern; duplicates summed, explicit zeros of the residual blocks kept
    P = sp.csc_matrix(
        (np.concatenate([b.data, np.zeros(rows.size)]), (np.concatenate([b.row, rows]), np.concatenate([b.col, cols]))),
        shape=P_base.shape,
    )
    P.sum_duplicates()
    P.sort_indices()
    pos = csc_positions(P, rows, cols)
    return GaussNewtonMap(P=P, rows=rows, cols=cols, pos=pos, src=np.concatenate(src_l), base=P.data[pos].copy())


def csc_positions(M: sp.csc_matrix, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Data-array positions of the entries (rows, cols) of the sorted CSC matrix M."""
    pos = np.empty(rows.size, dtype=np.int64)
    for k, (r, c) in enumerate(zip(rows, cols, strict=True)):
        lo, hi = M.indptr[c], M.indptr[c + 1]
        pos[k] = lo + np.searchsorted(M.indices[lo:hi], r)
    return pos


def constraint_matrix(L: QPLayout) -> tuple[sp.csc_matrix, np.ndarray, list[np.ndarray]]:
    """CSC constraint matrix, the CSC-data positions of the dynamics Jacobian entries and those of the
    path-constraint Jacobian entries (one array per copy: hard 1, soft 2)."""
    N, nx, nu, nX = L.N, L.nx, L.nu, L.nX
    i, c, r = np.meshgrid(np.arange(N), np.arange(nx), np.arange(nx), indexing="ij")
    # -A_i[r, c] in buffer order (i, c, r)
    rows_a, cols_a = ((i + 1) * nx + r).ravel(), (i * nx + c).ravel()
    i, c, r = np.meshgrid(np.arange(N), np.arange(nu), np.arange(nx), indexing="ij")
    rows_b, cols_b = ((i + 1) * nx + r).ravel(), (nX + i * nu + c).ravel()  # -B_i[r, c]
    rows_e = np.arange(nX)  # +1 on x_k in state-definition block k
    cols_e = np.arange(nX)
    rows_x = (N + 1) * nx + np.arange(N * nx)  # x bounds, stages 1..N
    cols_x = nx + np.arange(N * nx)
    rows_u = (2 * N + 1) * nx + np.arange(N * nu)
    cols_u = nX + np.arange(N * nu)
    rows_l = [rows_a, rows_b, rows_e, rows_x, rows_u]
    cols_l = [cols_a, cols_b, cols_e, cols_x, cols_u]
    vals_l = [np.ones(rows_e.size + rows_x.size + rows_u.size)]
    nS = L.nS
    if nS:
        s_cols = nX + L.nU + np.arange(nS)
        r_xu = L.r_xu
        rows_l += [rows_x, r_xu + np.arange(nS), r_xu + np.arange(nS), r_xu + nS + np.arange(nS)]
        cols_l += [s_cols, cols_x, s_cols, s_cols]  # x + s >= lo; x - s <= hi; s >= 0
        vals_l += [np.ones(nS), np.ones(nS), -np.ones(nS), np.ones(nS)]
    nh, nSh, nz = L.nh, L.nSh, nx + nu
    h_rows, h_cols = [], np.empty(0, dtype=np.int64)
    if nh:  # J_i (nh, nz) in buffer order (i, c, r): column-major (nh, nz N) output
        i, c, r = np.meshgrid(np.arange(N), np.arange(nz), np.arange(nh), indexing="ij")
        h_cols = np.where(c < nx, i * nx + c, nX + i * nu + (c - nx)).ravel()
        h_rows = [L.m_box + k * N * nh + (i * nh + r).ravel() for k in range(2 if nSh else 1)]
    if nSh:  # h + s >= lo; h - s <= hi; s >= 0 (5.16)
        s_cols = nX + L.nU + nS + np.arange(nSh)
        r_h = L.m_box + np.arange(nSh)
        rows_l += [r_h, r_h + nSh, r_h + 2 * nSh]
        cols_l += [s_cols, s_cols, s_cols]
        vals_l += [np.ones(nSh), -np.ones(nSh), np.ones(nSh)]
    for hr in h_rows:
        rows_l.append(hr)
        cols_l.append(h_cols)
    rows = np.concatenate(rows_l)
    cols = np.concatenate(cols_l)
    n_jac = rows_a.size + rows_b.size
    n_h = sum(hr.size for hr in h_rows)
    ids = np.arange(rows.size, dtype=float) + 1.0  # unique non-zero markers
    A = sp.csc_matrix((ids, (rows, cols)), shape=(L.m, L.n))
    A.sort_indices()
    if A.nnz != rows.size:  # pragma: no cover - structural bug guard
        raise SolverError("rti", "duplicate entries in the constraint pattern", "report this bug")
    pos = np.empty(rows.size, dtype=np.int64)
    pos[A.data.astype(np.int64) - 1] = np.arange(A.nnz)
    A.data[:] = 0.0
    n_end = rows.size - n_h
    A.data[pos[n_jac:n_end]] = np.concatenate(vals_l)
    pos_h = [pos[n_end + k * h_cols.size : n_end + (k + 1) * h_cols.size] for k in range(len(h_rows))]
    return A, pos[:n_jac], pos_h
