"""Online update of GP-MPC's disturbance model by a sliding dictionary of recent measurements (issue 21, item 4;
after the sliding dictionary of Kabzan et al. 2019), on top of the offline sparse GP.

Symbols: P outputs (joints), D = nx + nu GP inputs z = [q, qd, u], W dictionary size (``size``).

Every control period gives one residual sample of the offline model (4.33): with the last applied input u_k,
    y_k = pinv(B_d) (x_(k+1) - A x_k - B u_k),     r_k = y_k - mu_off(z_k)          (residual of the offline GP)
The W most recent samples (every ``stride``-th period) form the dictionary (Z_W (W, D), R_W (W, P)). Per output p
a zero-mean GP with the offline GP's own SE-ARD kernel k_p (lengthscales, signal and noise variance in original
units; eq. 4.16) explains r on the dictionary; its posterior mean is the correction
    c_p(z) = k_p(z, Z_W)^T alpha_p,    alpha_p = (K_p(Z_W, Z_W) + sigma_n,p^2 I)^-1 R_W[:, p]      (4.35 with W points)
recomputed from the dictionary after every new sample (W^3/3 flops per output). The OCP plans with
mu_off(z) + c(z) in the mean dynamics (4.41); Z_W and alpha (P, W) enter it as stage parameters (the same for every
stage), so the compiled OCP never changes. The covariance propagation and the tightening (4.42-4.51) keep the
offline GP's variance and mean Jacobian (the correction is a local mean shift; its own variance is not propagated).
An empty dictionary gives c = 0, the offline GP-MPC exactly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Integral

import casadi as ca
import numpy as np

from gpmpc.errors import ConfigError

KEYS = ("size", "stride")


@dataclass(frozen=True)
class OnlineSettings:
    """``size`` W >= 1 dictionary points, a new one every ``stride`` >= 1 control periods."""

    size: int = 20
    stride: int = 1


def parse_online(spec: Mapping | None, field: str = "online") -> OnlineSettings | None:
    """The settings of ``spec`` ({size, stride}, either omitted for its default), None when off (null)."""
    if spec is None:
        return None
    if not isinstance(spec, Mapping):
        raise ConfigError(field, f"must be null or a mapping {{size, stride}}, got {spec!r}", "e.g. {size: 20}")
    unknown = sorted(set(spec) - set(KEYS))
    if unknown:
        raise ConfigError(f"{field}.{unknown[0]}", "unknown key", f"use only {list(KEYS)}")
    out = {}
    for key in KEYS:
        value = spec.get(key, getattr(OnlineSettings, key))
        if isinstance(value, bool) or not isinstance(value, Integral) or int(value) < 1:
            raise ConfigError(f"{field}.{key}", f"must be an integer >= 1, got {value!r}", "e.g. size 20, stride 1")
        out[key] = int(value)
    return OnlineSettings(**out)


@dataclass(frozen=True)
class SEKernel:
    """SE-ARD kernels of the P outputs in original units: lengthscales (P, D), signal_var (P,), noise_var (P,)."""

    lengthscales: np.ndarray
    signal_var: np.ndarray
    noise_var: np.ndarray

    @classmethod
    def of(cls, hyperparameters: Mapping, P: int, D: int, field: str) -> SEKernel:
        """From {lengthscales, signal_var, noise_var} (e.g. a trained GP's), checked for shape and positivity."""
        try:
            ls = np.asarray(hyperparameters["lengthscales"], dtype=float).reshape(P, D)
            sf2 = np.asarray(hyperparameters["signal_var"], dtype=float).reshape(P)
            nv = np.asarray(hyperparameters["noise_var"], dtype=float).reshape(P)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                field,
                f"needs lengthscales ({P}, {D}), signal_var ({P},) and noise_var ({P},): {exc}",
                "pass the trained GP's hyperparameters (gpmpc.stages.rollout does)",
            ) from None
        for name, v in (("lengthscales", ls), ("signal_var", sf2), ("noise_var", nv)):
            if not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise ConfigError(field, f"{name} must be finite and > 0", "pass the trained GP's hyperparameters")
        return cls(ls, sf2, nv)

    def matrix(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """k_p(a_i, b_j) (P, n_a, n_b) of a (n_a, D), b (n_b, D) (eq. 4.16)."""
        sa, sb = a[None] / self.lengthscales[:, None], b[None] / self.lengthscales[:, None]
        d2 = (sa * sa).sum(-1)[:, :, None] + (sb * sb).sum(-1)[:, None, :] - 2.0 * sa @ sb.transpose(0, 2, 1)
        return self.signal_var[:, None, None] * np.exp(-0.5 * np.maximum(d2, 0.0))


def correction_function(kernel: SEKernel, W: int) -> ca.Function:
    """``online(z (D,1), p (W D + P W,1)) -> (c (P,1), dc/dz (P, D))`` with p = [vec_rows(Z_W); vec_rows(alpha)]:
    c_p = sum_i alpha_pi k_p(z, Z_W,i) and its Jacobian -sum_i alpha_pi k_pi (z - Z_W,i)^T / l_p^2 (closed form)."""
    P, D = kernel.lengthscales.shape
    z = ca.SX.sym("z", D)
    p = ca.SX.sym("p", W * D + P * W)
    Zw = ca.reshape(p[: W * D], D, W).T  # (W, D): row i = dictionary point i
    alpha = ca.reshape(p[W * D :], W, P).T  # (P, W)
    diff = ca.repmat(z.T, W, 1) - Zw  # (W, D)
    sq = diff * diff  # shared by the outputs
    c, dc = [], []
    for j in range(P):
        inv_l2 = ca.DM(1.0 / kernel.lengthscales[j] ** 2).T  # (1, D)
        d2 = ca.mtimes(sq, inv_l2.T)  # (W, 1)
        wk = alpha[j, :].T * (float(kernel.signal_var[j]) * ca.exp(-0.5 * d2))  # (W, 1): alpha_i k_i
        c.append(ca.sum1(wk))
        dc.append(-ca.mtimes(wk.T, diff) * inv_l2)  # (1, D)
    return ca.Function("online_correction", [z, p], [ca.vertcat(*c), ca.vertcat(*dc)], ["z", "p"], ["c", "dc"])


class SlidingDictionary:
    """The last W residual samples and the posterior weights alpha (P, W) of their GP (see the module docstring).

    The points live in a ring of W slots (a new point overwrites the oldest); the kernel matrix K_p + sigma_n,p^2 I of
    the slots is kept and only the new point's row and column are computed (P W D work), then one batched solve gives
    alpha. Slot order does not change the posterior (permutation invariance); unfilled slots carry alpha = 0."""

    def __init__(self, kernel: SEKernel, settings: OnlineSettings) -> None:
        self.kernel, self.settings = kernel, settings
        P, D = kernel.lengthscales.shape
        self.P, self.D, self.W = P, D, settings.size
        self.params = np.zeros(self.W * D + P * self.W)
        self._zw = self.params[: self.W * D].reshape(self.W, D)  # views into params: the OCP's stage parameters
        self.alpha = self.params[self.W * D :].reshape(P, self.W)
        self.reset()

    def reset(self) -> None:
        """Empty dictionary (c = 0)."""
        self.params[:] = 0.0
        self._r = np.zeros((self.W, self.P))
        self._K = np.zeros((self.P, self.W, self.W))
        self._n = self._seen = self._taken = 0

    @property
    def n_points(self) -> int:
        return self._n

    def add(self, z: np.ndarray, r: np.ndarray) -> bool:
        """Offer the sample (z (D,), residual r (P,)); taken every ``stride``-th offer (the oldest point leaves when
        full) and alpha recomputed. Returns whether it was taken. A non-finite sample is skipped."""
        self._seen += 1
        if (self._seen - 1) % self.settings.stride or not (np.all(np.isfinite(z)) and np.all(np.isfinite(r))):
            return False
        slot = self._taken % self.W
        self._taken += 1
        self._n = n = min(self._n + 1, self.W)
        self._zw[slot], self._r[slot] = z, r
        k = self.kernel.matrix(self._zw[slot : slot + 1], self._zw[:n])[:, 0, :]  # (P, n): the new row and column
        self._K[:, slot, :n] = k
        self._K[:, :n, slot] = k
        self._K[:, slot, slot] += self.kernel.noise_var
        # (4.35): K_p + sigma_n^2 I is positive definite (sigma_n > 0); one batched solve for all outputs
        self.alpha[:, :n] = np.linalg.solve(self._K[:, :n, :n], self._r[:n].T[:, :, None])[:, :, 0]
        return True

    def correction(self, z: np.ndarray) -> np.ndarray:
        """c(z) (P,) of the current dictionary (numpy; the OCP uses :func:`correction_function`)."""
        if self._n == 0:
            return np.zeros(self.P)
        k = self.kernel.matrix(np.asarray(z, float).reshape(1, self.D), self._zw[: self._n])[:, 0, :]  # (P, n)
        return (k * self.alpha[:, : self._n]).sum(-1)
