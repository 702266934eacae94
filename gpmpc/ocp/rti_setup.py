"""Construction of the RTI solver's state from the OCP, in named steps (called by
:class:`gpmpc.ocp.rti.RTISolver`'s constructor in this order): the QP layout, the iterates, the QP vectors, the
CasADi calls of the preparation phase, the fixed-sparsity matrices, the linearisation at the origin. Also the
per-step writing of the linearised path-constraint rows and the input checks shared with the reference solvers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from gpmpc.errors import NonFiniteDataError, SolverError
from gpmpc.ocp.codegen import compile_function
from gpmpc.ocp.linearisation import PrepBuffers, stage_calls
from gpmpc.ocp.qp_assembly import constraint_matrix, gauss_newton_pattern, qp_vectors, stage_hessian
from gpmpc.ocp.qp_layout import QPLayout, shift_permutations
from gpmpc.ocp.stagefns import constant_jacobian


class RTIStructure:
    """Base of :class:`gpmpc.ocp.rti.RTISolver`: its arrays, index maps and CasADi calls (see the module
    docstring); ``ocp``, ``N``, ``nx``, ``nu``, ``codegen``, ``compile_s`` and ``compiled`` are set before the
    steps run."""

    def _init_layout(self) -> None:
        """Sizes and offsets of the QP (:class:`~gpmpc.ocp.qp_layout.QPLayout`) and the stage parameters."""
        L = self.layout = QPLayout.of(self.ocp)
        self._nX, self._nU, self._nS, self._nSh, self.nh = L.nX, L.nU, L.nS, L.nSh, L.nh
        self._n, self._m, self._m_box = L.n, L.m, L.m_box
        self.n_p = self.ocp.n_p
        self._params = np.zeros((self.N + 1, self.ocp.n_p))  # stage parameters, row i = stage i (N: terminal)
        self._pin = [self._params] if self.ocp.n_p else []  # extra input of the horizon functions

    def _init_iterates(self) -> None:
        """Iterates (z, y), their shifted copies (zb, yb), the linearisation point (xb, ub) viewing zb."""
        L = self.layout
        self._z = np.zeros(L.n)
        self._y = np.zeros(L.m)
        self._zb = np.zeros(L.n)
        self._yb = np.zeros(L.m)
        self._xb = self._zb[: L.nX].reshape(L.N + 1, L.nx)
        self._ub = self._zb[L.nX : L.nX + L.nU].reshape(L.N, L.nu)
        self._perm_z, self._perm_y = shift_permutations(L)

    def _init_vectors(self) -> None:
        """q, l, u with their constant entries and the stage views prepare() and feedback() write."""
        V = self.vectors = qp_vectors(self.ocp, self.layout)
        self._q, self._l, self._u = V.q, V.l, V.u
        self._qx, self._qN, self._qu = V.qx, V.qN, V.qu
        self._l_dyn, self._u_dyn, self._l_xb, self._u_xb = V.l_dyn, V.u_dyn, V.l_xb, V.u_xb
        self._xmin, self._xmax, self._margin_cap = V.xmin, V.xmax, V.margin_cap
        self._l_h, self._u_h, self._hlo, self._hhi = V.l_h, V.u_h, V.hlo, V.hhi
        self._negQ = -self.ocp.Q_stage  # stage weights with the OCP's cost scaling, the terminal unscaled
        self._negP = -self.ocp.P

    def _init_stage_calls(self) -> None:
        """The preparation-output buffer and the (fused, compiled when enabled) CasADi calls writing it."""
        B = PrepBuffers.of(self.ocp)
        self._libraries: dict = {}  # name -> library of each generated function (gpmpc.ocp.native_prepare)
        self._prep, self._linbuf, self._lin_c, self._lin_jac = B.prep, B.linbuf, B.lin_c, B.lin_jac
        self._margins = B.margins
        self._gn_Hall, self._gn_g, self._gn_gN = B.gn_Hall, B.gn_g, B.gn_gN
        self._hbuf, self._h_d, self._h_J = B.hbuf, B.h_d, B.h_J
        C = stage_calls(self.ocp, B, self._xb, self._ub, self._pin, self.codegen, self._maybe_compile)
        self.functions = C.functions  # VM functions (inspection)
        self._fused, self._lin, self._margin_call, self._gn, self._hcall = C.fused, C.lin, C.margin, C.gn, C.h

    def _init_matrices(self) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """Fixed-sparsity Hessian (with the Gauss-Newton blocks at the origin) and constraint matrix; their data
        arrays ``_Px`` / ``_Ax`` are written in place by prepare()."""
        P_qp = stage_hessian(self.ocp, self.layout)
        if self._gn is not None:
            G = gauss_newton_pattern(
                P_qp, self.layout, self.ocp.residual is not None, self.ocp.terminal_residual is not None
            )
            P_qp = G.P
            self._gn_rows, self._gn_cols, self._gn_pos, self._gn_src = G.rows, G.cols, G.pos, G.src
            self._Px, self._gn_base = P_qp.data, G.base
            self._gn_tmp = np.empty_like(self._gn_base)
            self._gn()
            if np.isfinite(self._gn_Hall).all():
                self._Px[self._gn_pos] = self._gn_base + self._gn_Hall[self._gn_src]
        A_qp, self._pos_jac, self._pos_h = constraint_matrix(self.layout)
        self._Ax = A_qp.data  # CSC data array, written in place
        return P_qp, A_qp

    def _initial_linearisation(self) -> None:
        """Linearisation at the origin (sets the constant data of affine problems once)."""
        self._lin()
        if not np.all(np.isfinite(self._linbuf)):
            if self.ocp.affine:
                raise SolverError("rti", "affine dynamics are not finite at the origin", "check F")
            self._linbuf[:] = 0.0  # placeholder values; every prepare() re-linearises
        self._Ax[self._pos_jac] = self._lin_jac
        self._l_dyn[:] = self._lin_c
        self._u_dyn[:] = self._lin_c
        if self.nh:
            self._update_path(initial=True)

    def _fixed_qp_matrices(self) -> bool:
        """True when P and A of the QP are the same at every step (only q, l, u change)."""
        ocp = self.ocp
        if not ocp.affine or ocp.nh or ocp.margin_fn is not None:
            return False
        return all(fn is None or constant_jacobian(fn) for fn in (ocp.residual, ocp.terminal_residual))

    def _maybe_compile(self, fn: ca.Function) -> ca.Function:
        """``fn`` as generated C when code generation is enabled (cached, see
        :mod:`gpmpc.ocp.codegen`), else unchanged."""
        out = compile_function(fn, self.codegen)
        self.compile_s += out.compile_s
        self.compiled = self.compiled or out.compiled
        if out.compiled:
            self._libraries[fn.name()] = out.path
        return out.fn

    def _check_x0(self, x0: np.ndarray) -> np.ndarray:
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (self.nx,):
            raise SolverError("rti", f"state has {x0.shape[0]} entries, expected {self.nx}", "pass x = [q, qd]")
        if not np.isfinite(x0).all():
            raise NonFiniteDataError(
                "initial state x0", int(np.flatnonzero(~np.isfinite(x0))[0]), "the measured state must be finite"
            )
        return x0

    def _update_path(self, initial: bool = False, evaluate: bool = True) -> bool:
        """Linearise h at (xb, ub) (unless the fused call did) and write its Jacobian rows and bounds
        h_lo - d <= J z <= h_hi - d; False when non-finite (nothing written)."""
        if evaluate:
            self._hcall()
        if evaluate and not np.isfinite(self._hbuf).all():
            if initial:
                self._hbuf[:] = 0.0
            else:
                return False
        for pos in self._pos_h:
            self._Ax[pos] = self._h_J
        np.subtract(self._hlo, self._h_d, out=self._l_h)
        np.subtract(self._hhi, self._h_d, out=self._u_h)
        return True
