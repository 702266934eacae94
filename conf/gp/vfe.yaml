# VFE sparse GP (Titsias 2009 collapsed bound; eqs. 4.26-4.29), one GP per output, all outputs batched in torch float64.
# Kernel hyperparameters AND inducing inputs maximise the collapsed ELBO (q(u) at its analytic optimum, 4.29).
method: vfe 
num_inducing: 20        # M~, number of inducing points per output
optimizer: lbfgs        # lbfgs (see lbfgs_outputs; stops by the rules below) | adam (thesis-style, exactly
                        # `iterations` steps; use ~2000+ iterations and learning_rate ~0.01-0.05)
iterations: 1000        # CAP on L-BFGS iterations (a safety net; the run normally ends by `tolerance`)
learning_rate: 1.0      # L-BFGS initial step (use ~0.05 with adam)
lbfgs_outputs: separate # separate: one L-BFGS per output (its own curvature memory, Armijo line search and stopping
                        # rule), each output alone over the numpy bound, the outputs side by side in `output_workers`
                        # processes (gpmpc/gp/separate_lbfgs.py, gpmpc/gp/lbfgs_one.py; `gpmpc bench gp` on the set
                        # below: 1.77 s, 1.7-1.8 s in repeated fits on the 2-core machine) |
                        # summed: one L-BFGS (torch, strong Wolfe) on the sum of the outputs' objectives. On the real
                        # UR10e log (N 2700, D 18, P 6, M~ 20; measured on the 2-core machine, same session) separate
                        # reached a bound of 21 449 nat in 8.4-9.1 s (outputs stopped after 98..635 iterations),
                        # summed 21 173 nat in 10.4 s (513 iterations; Adam-40 000: 21 575): one shared step length
                        # and stopping rule leave the outputs with small |f| (outputs 4-6 there) under-fitted.
# L-BFGS stopping rules, per output p with `separate` (on f_p) and on the sum f with `summed` (nats):
#   tolerance: stop when the mean relative gain per iteration over the last `tolerance_window` (w) iterations is
#     <= tolerance: separate: |f_k - f_(k-w)| <= w * tolerance * max(N, |f_k|) (N samples: one nat per sample
#     is the floor of the scale); summed: <= w * tolerance * max(1, |f_k|) (gpmpc/gp/optimise.py). The joint
#     problem (hyperparameters + M x D inducing coordinates per output) has no sharp optimum: the bound keeps
#     creeping up for thousands of iterations (summed on the UR10e log: ~21 180 nat at 500, 21 400 at 1000,
#     21 495 at 2500 iterations). With summed, 3e-5 stopped there after 513 iterations and 1e-5 after 882 without
#     lowering the 5-fold CV RMSE (each was lower on 3 of the 6 outputs); planar2_train stops after ~70. The
#     window (20) keeps one short line-search step from ending a run that is still moving.
#   grad_tolerance: stop when max |d(-f/N)/d theta| <= grad_tolerance (per-sample loss gradient; 0 = off).
tolerance: 3.0e-5
tolerance_window: 20
grad_tolerance: 1.0e-6
history_size: 50        # L-BFGS curvature pairs (per output with separate). summed on the UR10e set: 100 pairs took
                        # ~20 % of the training time and more iterations than 50 (552 vs 513); separate: 20 and 30
                        # pairs ended 7-44 nat lower, 10 pairs 349 nat lower (measured)
batch_size: 128         # unused (full-batch objective)
noise_std_floor: 1.0e-4 # lower bound on the noise std sigma_n (original target units)
jitter: 1.0e-6          # added to K_uu's diagonal, relative to the signal variance, in training, predict() and the CasADi
                        # export alike; where K_uu + jitter sf2 I still does not factorise, more is added (x10 steps from
                        # 1e-10 of its mean diagonal, gpmpc/gp/linalg.py), deterministically, so all three use the same
                        # matrix. The trained artifact records per output the jitter used, the effective rank of the
                        # inducing set and the bound as optimised and jitter-free (metadata.conditioning;
                        # gpmpc/gp/conditioning.py). This jitter is a regulariser: on ur10e_joint (`gpmpc bench gp`,
                        # 2-core machine) 1e-6 gave a jitter-free bound of 20 997 nat, 1e-10 21 138 nat, a fit with
                        # 1e-10 run to full convergence more on every output. Why 1e-6 stays the default (measured,
                        # same command, bench data): with 1e-10 the exported variance differs from predict() by 5.5e-9
                        # (1e-6: 2.7e-10; issue 24 asks <= 1e-9). At the training inputs the variance is ~5e-7 sf2
                        # there (output 6), so a change of the kernel values by their rounding (6.7e-16) moves it by up
                        # to 2e-9 in any implementation (numpy's two-term form against predict()'s own: 2.1e-9; a
                        # 40-digit evaluation: predict() 0.4-7.5e-10 off, the export 1.6-3.3e-9): two correct codes
                        # cannot agree to 1e-9 at that conditioning. 1e-10 trains in 2.18 s (1e-6: 1.61 s)
reinit_rounds: 0        # after L-BFGS, rounds that replace the redundant inducing inputs (conditional variance given
                        # the others <= reinit_tolerance sf2: beyond the effective rank) by the training inputs of
                        # largest conditional variance and train those outputs on (fresh memory, each round up to
                        # `iterations`); an output keeps a round only if its objective rose (gpmpc/gp/collapsed_train.py;
                        # needs lbfgs + separate). 0 = off (issue 24; measured in the note, not yet the default)
reinit_tolerance: 1.0e-6 # conditional variance (relative to sf2) at or below which an inducing input is redundant
init_inducing: kmeans   # kmeans | random (seeded subset of the training inputs) | greedy (training inputs of largest
                        # conditional variance one after another, at the initial lengthscale; deterministic)
warm_start_steps: 0     # full-batch Adam steps (size warm_start_learning_rate) before L-BFGS starts (0 = none).
                        # On ur10e_joint (measured): with summed L-BFGS, 300 steps raised the bound from 21 173 to
                        # 21 241 nat; with separate, 300 steps ended at 21 449 nat (as without them) in 11.5-13 s
                        # instead of 8.3-9 s, and 100 steps moved the 3-seed CV RMSE by -17 % .. +5 % per output
                        # (one seed to another moved one output by up to 57 %, conf/bench/gp.yaml). Not the default:
                        # it costs time and buys no bound
warm_start_learning_rate: 0.05
lengthscale_prior_std: 2.0     # type-II MAP: log-normal prior log l ~ N(log median, std^2) on every lengthscale l
                               # (standardised input units; gpmpc/gp/hyperprior.py); null = type-II maximum likelihood.
                               # Without it, L-BFGS switched inputs off early (lengthscale -> 1e2..1e5 while the inducing
                               # inputs were still poorly placed) that Adam-40 000 keeps; measured on ur10e_joint (5-fold
                               # time-block CV, 3 seeds, 2-core machine): RMSE vs the Adam baseline per output went from
                               # -0.8/+10.1/-6.5/+4.0/-13.3/+9.7 % to -17.0/-4.8/-5.4/+4.1/-16.0/+3.9 % (`gpmpc bench gp`)
                               # at the same training time (8.7 s; std 1.0 in a side study: -13/-20/-8.8/+1.7/-15/+12 %);
                               # the bound itself moved by < 2 nat (21 447 vs 21 448)
lengthscale_prior_median: 3.0  # median of that prior (standardised input units; = the initial lengthscale)
restarts: 1             # fits from init_inducing and restarts-1 more seeded random subsets (seed+1, ...); per output the
                        # one with the highest objective is kept (costs restarts x the training time)
log_every: 5            # record the training curve (objective, training RMSE, hyperparameters) every this many
                        # iterations (and at the stop); the RMSE needs an extra pass, so not every iteration
num_threads: 1          # torch intra-op threads (null = all cores). 1: on a shared 2-core machine 2 threads ran 26x slower (spinning)
                        # (VFE's bound itself is numpy; torch only forms exp(K_uf), and in the output workers on one thread)
device: cpu             # torch device (cpu; cuda only where available); VFE's bound is computed on the CPU (numpy) on any device
output_workers: null    # worker processes (forked; where the OS has no fork, one after another) that train the outputs
                        # side by side with separate L-BFGS, each output alone over the numpy bound
                        # (gpmpc/gp/separate_lbfgs.py); null = all cores, 1 = in this process. The result is the same
                        # for any value: an output's run does not depend on the others, and the BLAS is held at one
                        # thread meanwhile
