"""Layout of the RTI QP: variable and row offsets, the shift maps, the back-end choice.

QP variables z = [x_0, ..., x_N, u_0, ..., u_{N-1}, s_1..s_N (soft x box), s^h_0..s^h_{N-1} (soft path)].

Constraint rows (hard boxes, no path constraints: m = (2N+1) nx + N nu):
  [0, (N+1) nx)              state-definition rows: block 0 is x_0 = x0 (filled in feedback()),
                             block i+1 is x_{i+1} - A_i x_i - B_i u_i = c_i
  [r_xb, r_ub)               x_i box for stages i = 1..N (shrunk by the margins; soft: x + s >= lo)
  [r_ub, r_xu)               u_i box for stages i = 0..N-1
  soft x box (5.16):         [r_xu, r_xu + nS) x - s <= hi, then [r_xu + nS, m_box) s >= 0
  path rows:                 [m_box, m_box + N nh) lo <= h (soft: h + s >= lo), soft: h - s <= hi, s >= 0
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gpmpc.ocp.problem import OCP
from gpmpc.ocp.qp.hpipm_shim import native_available
from gpmpc.ocp.qp.riccati import riccati_available

log = logging.getLogger("gpmpc.ocp.rti")


@dataclass(frozen=True)
class QPLayout:
    """Sizes and first rows of the blocks of the RTI QP (module docstring)."""

    N: int
    nx: int
    nu: int
    nh: int
    nX: int  # states x_0..x_N
    nU: int  # inputs u_0..u_{N-1}
    nS: int  # slacks of the soft x box rows
    nSh: int  # slacks of the soft path constraints
    n: int  # variables
    m: int  # rows
    m_box: int  # first path row
    r_xb: int  # first x-bound row
    r_ub: int  # first u-bound row
    r_xu: int  # first soft upper-bound row (x - s <= hi)

    @classmethod
    def of(cls, ocp: OCP) -> QPLayout:
        N, nx, nu, nh = ocp.N, ocp.nx, ocp.nu, ocp.nh
        nX, nU = (N + 1) * nx, N * nu
        nS = N * nx if ocp.soft else 0  # slacks of the soft x box rows (5.16)
        nSh = N * nh if ocp.h_soft else 0  # slacks of the soft path constraints (5.16)
        m_box = (2 * N + 1) * nx + N * nu + 2 * nS  # soft: + (x - s <= hi) rows and s >= 0 rows
        m = m_box + N * nh + 2 * nSh  # path rows (soft: h + s >= lo, h - s <= hi, s >= 0)
        return cls(
            N=N,
            nx=nx,
            nu=nu,
            nh=nh,
            nX=nX,
            nU=nU,
            nS=nS,
            nSh=nSh,
            n=nX + nU + nS + nSh,
            m=m,
            m_box=m_box,
            r_xb=(N + 1) * nx,
            r_ub=(2 * N + 1) * nx,
            r_xu=(2 * N + 1) * nx + N * nu,
        )


def backend_settings(
    ocp: OCP, qp_settings: Mapping | None, build: Mapping, fixed_matrices: bool = False
) -> tuple[str, dict]:
    """(back-end name, adapter settings) for ``qp_settings`` (key ``backend``, see :class:`gpmpc.ocp.rti.RTISolver`):
    the stage-structured adapters (riccati, hpipm, hpipm_casadi) get the OCP layout, riccati also whether the QP's
    matrices are the same at every step (``fixed_matrices``); ``riccati`` and ``hpipm`` fall back to ``hpipm_casadi``
    without a C compiler."""
    N, nx, nu = ocp.N, ocp.nx, ocp.nu
    settings = dict(qp_settings or {})
    backend = str(settings.pop("backend", "osqp"))
    if backend == "hpipm" and not native_available(build):
        log.warning("rti: no C compiler for HPIPM's C layer; using HPIPM through CasADi (hpipm_casadi)")
        backend = "hpipm_casadi"
    if backend == "riccati" and not riccati_available(build):
        log.warning("rti: no C compiler for the riccati QP solver; using HPIPM through CasADi (hpipm_casadi)")
        backend = "hpipm_casadi"  # which leaves riccati's own options out (hpipm_options.hpipm_settings)
    if backend in ("hpipm", "riccati"):  # a C solver on the stage structure, native soft constraints
        settings.update(N=N, nx=nx, nu=nu, soft_x=ocp.soft, nh=ocp.nh, soft_h=ocp.h_soft, **build)
        if backend == "riccati":
            settings["fixed_matrices"] = bool(fixed_matrices)
    elif backend == "hpipm_casadi":  # CasADi's conic interface: slacks extend the stage inputs
        slack_stage = np.concatenate(
            [
                np.repeat(np.arange(1, N + 1), nx) if ocp.soft else [],
                np.repeat(np.arange(N), ocp.nh) if ocp.h_soft else [],
            ]
        )
        settings.update(N=N, nx=nx, nu=nu, slack_stage=slack_stage.astype(np.int64))
    return backend, settings


def shift_permutations(L: QPLayout) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays implementing 'shift by one stage, duplicate the last' on z and on y."""
    N, nx, nu, nX = L.N, L.nx, L.nu, L.nX
    sx = np.minimum(np.arange(N + 1) + 1, N)  # state stage k <- k+1
    su = np.minimum(np.arange(N) + 1, N - 1)  # input stage k <- k+1
    px = (sx[:, None] * nx + np.arange(nx)).ravel()
    pu = nX + (su[:, None] * nu + np.arange(nu)).ravel()
    r_xb, r_ub = L.r_xb, L.r_ub
    sb = np.minimum(np.arange(N) + 1, N - 1)  # x-bound block k (stage k+1) <- block k+1
    blk = (sb[:, None] * nx + np.arange(nx)).ravel()
    py_xb = r_xb + blk
    py_ub = r_ub + (su[:, None] * nu + np.arange(nu)).ravel()
    nh = L.nh
    hblk = (su[:, None] * nh + np.arange(nh)).ravel()  # path rows / slacks of stage k <- k+1
    perm_z = np.concatenate(
        [
            px,
            pu,
            nX + L.nU + blk[: L.nS],  # slacks like x bounds
            nX + L.nU + L.nS + hblk[: L.nSh],
        ]
    )
    perm_y = [px, py_xb, py_ub]  # state-definition blocks shift like the states
    if L.nS:
        r_xu = r_ub + N * nu
        perm_y += [r_xu + blk, r_xu + L.nS + blk]
    for k in range(3 if L.nSh else (1 if nh else 0)):
        perm_y.append(L.m_box + k * N * nh + hblk)
    return perm_z, np.concatenate(perm_y)
