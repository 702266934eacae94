"""Variance gate of GP-MPC's mean correction (issue 21, item 4): shrink the GP's mean where its latent variance
says it extrapolates.

Per output j, with r_j = sigma_j^2(z) / sigma_f,j^2 the latent posterior variance relative to the prior signal
variance (0 at well-explained data, 1 where the data say nothing) and the knobs ``power`` p >= 1, ``floor`` f:

    w_j(z) = clip((1 - r_j) / (1 - f), 0, 1)^p           (w = 1 for r_j <= f, 0 for r_j >= 1)
    d_j(z) = w_j(z) mu_j(z)                               gated correction in the dynamics
    dd_j/dz = w_j dmu_j/dz + mu_j dw_j/dz                 its Jacobian in the linearisation

1 - r_j is the share of the prior variance the data explain at z (for one noisy datum it decays like k(z, x)^2,
faster than the mean itself); this is the shrinkage form of the brief, not a published rule. sigma_f,j^2 is read off
the GP function itself: the latent variance far from every datum, where a stationary kernel (the SE-ARD of
:mod:`gpmpc.gp.kernels`) vanishes and the variance equals the prior's. Only the mean is gated: the variance output,
and with it the chance-constraint tightening (4.51), is the GP's (the covariance propagation (4.43) linearises the
gated mean, as the dynamics do). The gated GP has the signature of
:func:`gpmpc.gp.casadi_export.inducing_form_function` (mean, var, dmean) plus the weights.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Real
from typing import Any

import casadi as ca
import numpy as np

from gpmpc.control.chance import gp_mean_jacobian
from gpmpc.errors import ConfigError

#: |z_i| of the probe points where the latent variance is read as the prior signal variance
FAR = 1.0e8
#: relative agreement the far probes' variances need (a stationary kernel gives identical values)
FAR_RTOL = 1.0e-9
KEYS = ("power", "floor")


@dataclass(frozen=True)
class VarianceGate:
    """w = clip((1 - var / prior_var) / (1 - floor), 0, 1)^power per output (see the module docstring)."""

    power: float = 1.0
    floor: float = 0.0


def _number(value: Any, field: str, fix: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise ConfigError(field, f"must be a finite number, got {value!r}", fix)
    return float(value)


def parse_variance_gate(spec: Mapping | None, field: str = "variance_gate") -> VarianceGate | None:
    """The gate of ``spec`` ({power: p >= 1, floor: f in [0, 1)}, either omitted for its default), None when off."""
    if spec is None:
        return None
    if not isinstance(spec, Mapping):
        raise ConfigError(field, f"must be null or a mapping {{power, floor}}, got {spec!r}", "e.g. {power: 2.0}")
    unknown = sorted(str(k) for k in spec if k not in KEYS)
    if unknown:
        raise ConfigError(field, f"unknown key(s) {unknown}", f"the gate takes {list(KEYS)}")
    power = _number(spec.get("power", 1.0), f"{field}.power", "e.g. power: 2.0 (>= 1)")
    if power < 1.0:
        raise ConfigError(f"{field}.power", f"must be >= 1, got {power}", "power: 1 (linear) or more (sharper)")
    floor = _number(spec.get("floor", 0.0), f"{field}.floor", "e.g. floor: 0.0")
    if not 0.0 <= floor < 1.0:
        raise ConfigError(f"{field}.floor", f"must lie in [0, 1), got {floor}", "floor: 0.0 (no dead band)")
    return VarianceGate(power=power, floor=floor)


def prior_variance(gp: ca.Function, field: str = "gp") -> np.ndarray:
    """(P,) prior signal variances sigma_f^2 of ``gp``: its latent variance at three points |z_i| ~ FAR (kernel values
    0), which must agree (a non-stationary variance is refused)."""
    D = gp.numel_in(0)
    alternating = np.where(np.arange(D) % 2 == 0, 1.0, -1.0)
    points = (FAR * np.ones(D), -FAR * np.ones(D), 0.1 * FAR * alternating)
    probes = [np.asarray(gp(p)[1], dtype=float).reshape(-1) for p in points]
    sf2 = probes[0]
    same = all(np.allclose(p, sf2, rtol=FAR_RTOL, atol=0) for p in probes[1:])
    if not (np.all(np.isfinite(sf2)) and np.all(sf2 > 0) and same):
        raise ConfigError(
            field,
            f"the variance gate needs the GP's prior signal variance, but its latent variance far from the data "
            f"is {[p.tolist() for p in probes]} at three far points (not one positive value per output)",
            "use a GP with a stationary kernel (gpmpc.gp, SE-ARD) or variance_gate: null",
        )
    return sf2


def gate_weight(var, prior_var: np.ndarray, gate: VarianceGate):
    """w of the module docstring for latent variances ``var`` (P,): a CasADi expression for an SX/MX/DM ``var``,
    else a numpy array."""
    if isinstance(var, (ca.SX, ca.MX, ca.DM)):
        s = ca.fmin(ca.fmax((1.0 - var / ca.DM(prior_var)) / (1.0 - gate.floor), 0.0), 1.0)
        return s if gate.power == 1.0 else s**gate.power
    rel = np.asarray(var, dtype=float) / prior_var
    return np.clip((1.0 - rel) / (1.0 - gate.floor), 0.0, 1.0) ** gate.power


def gated_gp(gp: ca.Function, gate: VarianceGate, field: str = "gp") -> ca.Function:
    """``gp`` with its mean gated: z -> (w mu, var, d(w mu)/dz, w), all (P, 1) but the Jacobian (P, D).

    d(w mu)/dz = diag(w) dmu/dz + diag(mu) dw/dz: dmu/dz is the GP's own (closed form where it has one), dw/dz the
    automatic derivative of w through the variance (the export writes no variance derivative by hand)."""
    sf2 = prior_variance(gp, field)
    P, D = gp.numel_out(0), gp.numel_in(0)
    sym = ca.MX if gp.is_a("MXFunction") else ca.SX
    z = sym.sym("z", D, 1)
    outs = gp.call([z])
    mu = ca.reshape(outs[0], P, 1)
    var = ca.reshape(outs[1], P, 1)
    dmu = gp_mean_jacobian(gp, z, outs)
    w = gate_weight(var, sf2, gate)
    dw = ca.jacobian(w, z)
    dmean = ca.repmat(w, 1, D) * dmu + ca.repmat(mu, 1, D) * dw
    return ca.Function(f"{gp.name()}_gated", [z], [w * mu, var, dmean, w], ["z"], ["mean", "var", "dmean", "weight"])
