"""Solution read-back of :class:`gpmpc.ocp.qp.hpipm_native.HPIPMNativeBackend`: the gather maps from HPIPM's output
arrays to the generic primal-dual solution (z, y), in the OSQP sign convention (see that module's docstring)."""

from __future__ import annotations

import numpy as np


class NativeSolutionMixin:
    """The solution maps and read-back of the native HPIPM adapter; uses the layout attributes its setup() sets
    (``N``, ``nx``, ``nh``, ``soft_x``, ``soft_h``, ``_L``, ``_m``, ``_n``, ``_slack_var``, ``_s_lo``, ``_s_rows``,
    ``_l1``, ``_l2``, ``_outbuf``)."""

    def _solution_maps(self, off: dict, zero: int) -> None:
        """Gather maps of :meth:`_solution`: y = s1 * out[i1] + s2 * out[i2] on every row but the s >= 0 rows."""
        L, N, nx, nh, m = self._L, self.N, self.nx, self.nh, self._m
        nX, nU = L["nX"], L["nU"]
        self._z_idx = np.r_[off["x"] + np.arange(nX), off["u"] + np.arange(nU)]
        ns = self._slack_var.size
        self._sl_idx, self._su_idx = off["sl"] + np.arange(ns), off["su"] + np.arange(ns)
        i1, i2 = np.full(m, zero), np.full(m, zero)
        s1, s2 = np.zeros(m), np.zeros(m)

        def put(rows, src1, sg1, src2=None, sg2=0.0):
            i1[rows], s1[rows] = src1, sg1
            if src2 is not None:
                i2[rows], s2[rows] = src2, sg2

        j = np.arange(nx)
        put(j, off["lam_ubx"] + j, 1.0, off["lam_lbx"] + j, -1.0)  # x0 rows
        put(nx + np.arange(N * nx), off["pi"] + np.arange(N * nx), -1.0)  # dynamics rows
        jx = nx + np.arange(N * nx)  # x bounds of stages 1..N in HPIPM's lam_*bx
        r_xb = L["r_xb"] + np.arange(N * nx)
        if self.soft_x:
            put(r_xb, off["lam_lbx"] + jx, -1.0)
            put(L["r_xu"] + np.arange(N * nx), off["lam_ubx"] + jx, 1.0)
        else:
            put(r_xb, off["lam_ubx"] + jx, 1.0, off["lam_lbx"] + jx, -1.0)
        ju = np.arange(nU)
        put(L["r_ub"] + ju, off["lam_ubu"] + ju, 1.0, off["lam_lbu"] + ju, -1.0)
        jh = np.arange(N * nh)
        r0 = L["m_box"]
        if nh and self.soft_h:
            put(r0 + jh, off["lam_lg"] + jh, -1.0)
            put(r0 + N * nh + jh, off["lam_ug"] + jh, 1.0)
        elif nh:
            put(r0 + jh, off["lam_ug"] + jh, 1.0, off["lam_lg"] + jh, -1.0)
        self._y_maps = (i1, s1, i2, s2)
        # rows of the lower / upper softened constraint of every slack (for the s >= 0 row multipliers)
        lo_rows = np.r_[L["r_xb"] + np.arange(L["nS"]), r0 + jh]
        hi_rows = np.r_[L["r_xu"] + np.arange(L["nS"]), r0 + (N * nh if self.soft_h else 0) + jh]
        self._s_lo_rows, self._s_hi_rows = lo_rows.take(self._s_lo), hi_rows.take(self._s_lo)

    def _solution(self) -> tuple[np.ndarray, np.ndarray]:
        """Generic (z, y) from HPIPM's solution (module docstring)."""
        o = self._outbuf
        z = np.empty(self._n)
        nxu = self._z_idx.size
        o.take(self._z_idx, out=z[:nxu])
        i1, s1, i2, s2 = self._y_maps
        y = o.take(i1)
        y *= s1
        y += s2 * o.take(i2)
        self._slack_solution(z, y)
        return z, y

    def _slack_solution(self, z: np.ndarray, y: np.ndarray) -> None:
        """The slack entries of z and the s >= 0 row multipliers of y, in place (nothing without soft constraints)."""
        if self._slack_var.size:  # slack s = max(sl, su); s >= 0 rows: l2 s + l1 + y_lo - y_hi + y_s = 0
            o = self._outbuf
            sv = np.maximum(o.take(self._sl_idx), o.take(self._su_idx))
            z[self._slack_var] = sv
            y[self._s_rows] = -(self._l2 * sv + self._l1 + y.take(self._s_lo_rows) - y.take(self._s_hi_rows))
