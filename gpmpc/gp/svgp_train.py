"""SVGP training loop (see :mod:`gpmpc.gp.svgp`): Adam on hyperparameters / inducing inputs, natural-gradient
or Adam steps on q(v), optional final collapsed q(v)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp.dataset import GPDataset
from gpmpc.gp.kernels import DTYPE, constrained_hyperparameters, with_torch_threads
from gpmpc.gp.svgp_objective import collapsed_q, natgrad_q, svgp_elbo_std

if TYPE_CHECKING:
    from gpmpc.gp.svgp import SVGP

LogFn = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


@with_torch_threads
def train_svgp(
    model: SVGP,
    dataset: GPDataset,
    *,
    iterations: int = 2000,
    learning_rate: float = 0.05,
    final_lr_fraction: float = 0.06,
    batch_size: int = 128,
    q_update: str = "natgrad",
    natgrad_step: float = 0.3,
    final_q: str = "collapsed",
    seed: int = 0,
    log_every: int = 50,
    device: str | torch.device = "cpu",
    train_inducing: bool = True,
    train_hyperparameters: bool = True,
    train_variational: bool = True,
    num_threads: int | None = 1,
    on_log: LogFn | None = None,
) -> SVGP:
    """Maximise the minibatch ELBO (4.30).

    Hyperparameters and inducing inputs: Adam with ``learning_rate``, decayed geometrically to
    ``learning_rate * final_lr_fraction`` at the last iteration (1.0 = constant; the decay removes
    most minibatch noise from the final parameters). q(v): ``q_update="natgrad"`` (natural-gradient
    steps of size ``natgrad_step`` on each minibatch, :func:`natgrad_q`, as in Hensman et al. 2013)
    or ``"adam"`` (q_mu, q_sqrt in the Adam parameter set). ``final_q="collapsed"`` finally sets q(v)
    to its exact maximiser of the same ELBO for the final hyperparameters and inducing inputs
    (:func:`collapsed_q`, full data, O(N M^2)); ``"none"`` keeps the last iterate.
    Minibatches of ``batch_size`` are drawn without replacement from a per-epoch permutation of a
    torch.Generator seeded with ``seed``. ``num_threads``: torch intra-op threads while training
    (1 is fastest for these small ops and reproducible; restored afterwards; None = leave).
    The ``train_*`` flags freeze parameter groups. ``on_log`` receives full-data diagnostics at
    iteration 0, every ``log_every`` iterations and at the end. Returns the trained model.
    """
    if q_update not in ("natgrad", "adam"):
        raise ConfigError("gp.q_update", f"unknown q(v) update {q_update!r}", "use 'natgrad' or 'adam'")
    if final_q not in ("collapsed", "none"):
        raise ConfigError("gp.final_q", f"unknown final q(v) step {final_q!r}", "use 'collapsed' or 'none'")
    if not 0.0 < final_lr_fraction <= 1.0:
        raise ConfigError(
            "gp.final_lr_fraction",
            f"must be in (0, 1], got {final_lr_fraction}",
            "use e.g. 0.06 (1.0 = constant learning rate)",
        )
    if not 0.0 < natgrad_step <= 1.0:
        raise ConfigError("gp.natgrad_step", f"must be in (0, 1], got {natgrad_step}", "use e.g. 0.1")
    xs, ys = model._standardised(dataset, device)
    N = xs.shape[0]
    s = model.standardisation
    y_std = torch.as_tensor(s.y_std, dtype=DTYPE, device=device)
    log_y_std = np.log(s.y_std)

    def t(a: np.ndarray, grad: bool) -> torch.Tensor:
        return torch.tensor(a, dtype=DTYPE, device=device, requires_grad=grad)

    raw = [t(a, train_hyperparameters) for a in (model.raw_lengthscale, model.raw_signal_var, model.raw_noise_std)]
    zu = t(model.inducing, train_inducing)
    adam_q = train_variational and q_update == "adam"
    q_mu, q_sqrt = t(model.q_mu, adam_q), t(model.q_sqrt, adam_q)
    params = [p for p in (*raw, zu, q_mu, q_sqrt) if p.requires_grad]
    natgrad = train_variational and q_update == "natgrad"

    def elbo(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        ls, sf2, nv = constrained_hyperparameters(*raw, model.noise_std_floor, y_std)
        return (*svgp_elbo_std(x, y, N, zu, q_mu, q_sqrt, ls, sf2, nv, model.jitter), nv)

    def current() -> SVGP:
        r = [p.detach().cpu().numpy() for p in raw]
        return model._replace(
            raw_lengthscale=r[0],
            raw_signal_var=r[1],
            raw_noise_std=r[2],
            inducing=zu.detach().cpu().numpy(),
            q_mu=q_mu.detach().cpu().numpy(),
            q_sqrt=q_sqrt.detach().cpu().numpy(),
        )

    def emit(it: int) -> None:
        if on_log is None:
            return
        with torch.no_grad():
            e, mean, _, _ = elbo(xs, ys)
        err = (mean - ys.T).cpu().numpy() * s.y_std[:, None]
        cur = current()
        on_log(
            it,
            e.cpu().numpy() - N * log_y_std,
            np.sqrt(np.mean(err**2, axis=1)),
            cur.lengthscales,
            cur.signal_variance,
            cur.noise_variance,
        )

    apply_final = final_q == "collapsed" and train_variational and iterations > 0

    def final() -> SVGP:
        if apply_final:
            with torch.no_grad():
                ls, sf2, nv = constrained_hyperparameters(*raw, model.noise_std_floor, y_std)
                new_mu, new_sqrt = collapsed_q(xs, ys, zu, ls, sf2, nv, model.jitter)
                q_mu.copy_(new_mu)
                q_sqrt.copy_(new_sqrt)
            emit(iterations)
        return current()

    emit(0)
    if iterations == 0 or not (params or natgrad):
        return final()
    opt = torch.optim.Adam(params, lr=learning_rate, fused=True) if params else None
    decay = final_lr_fraction ** (1.0 / (iterations - 1)) if iterations > 1 else 1.0
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=decay) if opt is not None else None
    gen = torch.Generator(device=device)
    gen.manual_seed(seed)
    B = min(batch_size, N)
    perm = torch.randperm(N, generator=gen, device=device)
    pos = 0
    for it in range(1, iterations + 1):
        if pos + B > N:
            perm = torch.randperm(N, generator=gen, device=device)
            pos = 0
        idx = perm[pos : pos + B]
        pos += B
        xb, yb = xs[idx], ys[idx]
        e, _, A, nv = elbo(xb, yb)
        if opt is not None:
            opt.zero_grad()
            (-e.sum() / N).backward()
            opt.step()
            sched.step()
        if natgrad:
            with torch.no_grad():
                new_mu, new_sqrt = natgrad_q(q_mu, q_sqrt, A.detach(), yb.T, nv.detach(), N / B, natgrad_step)
                q_mu.copy_(new_mu)
                q_sqrt.copy_(new_sqrt)
        if (it % log_every == 0 or it == iterations) and not (it == iterations and apply_final):
            emit(it)
    return final()
