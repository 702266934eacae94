"""Field tables of the HPIPM C layer (``hpipm_shim.c``): the order of its bind() input and output arrays (the shim's
I_* and O_* enums) and the bits of the ``fields`` mask passed to each solve, as used by
:mod:`gpmpc.ocp.qp.hpipm_native`."""

from __future__ import annotations

# field order of the C layer's bind() arrays (hpipm_shim.c enums)
_IN = (
    "A",
    "B",
    "b",
    "Q",
    "S",
    "R",
    "q",
    "r",
    "lbx",
    "ubx",
    "lbu",
    "ubu",
    "C",
    "D",
    "lg",
    "ug",
    "Zl",
    "Zu",
    "zl",
    "zu",
    "lbx_mask",
    "ubx_mask",
    "lbu_mask",
    "ubu_mask",
    "lg_mask",
    "ug_mask",
    "x0",
    "u0",
)
_OUT = ("x", "u", "sl", "su", "pi", "lam_lbx", "lam_ubx", "lam_lbu", "lam_ubu", "lam_lg", "lam_ug", "lam_ls", "lam_us")
_MATS = ("A", "B", "C", "D")  # from the constraint data
_HESS = ("Q", "S", "R", "Zl", "Zu")  # from the Hessian data
_GRAD = ("q", "r", "zl", "zu")
_BOUNDS = ("b", "lbx", "ubx", "lbu", "ubu", "lg", "ug")
_BIT = {f: 1 << k for k, f in enumerate(_IN)}
_GUESS_BIT = 1 << (len(_IN) - 2)
_INDEX_BIT = 1 << 31
_PRIMAL_ONLY_BIT = 1 << 30  # warm_start 2: no multiplier guess (first solve, after a failure)
