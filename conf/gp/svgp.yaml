# Sparse variational GP (Hensman et al. 2013; ELBO 4.30, prediction 4.52), one GP per output, torch float64.
method: svgp
num_inducing: 20        # M~, number of inducing points
iterations: 2000        # optimisation steps (Adam on hyperparameters + inducing inputs, natural gradients on q(u))
learning_rate: 0.05     # initial Adam step size (decays geometrically during training)
batch_size: 128         # minibatch size
noise_std_floor: 1.0e-4 # lower bound on the noise std sigma_n (original target units)
init_inducing: kmeans   # kmeans | random (seeded subset of the training inputs)
log_every: 50           # record the training curve every this many steps
num_threads: 1          # torch intra-op threads (null = all cores): minibatch-128 ops are too small to gain from
                        # a second thread, and extra threads spin badly when other processes share the cores
device: cpu             # torch device (cpu; cuda only where available)
# How the kernel hyperparameters (lengthscales, signal and noise variance) are chosen:
#   elbo     - learned with the SVGP ELBO together with the inducing inputs (thesis §6.1.2);
#   exact_ml - type-II ML of the exact GP (eqs. 4.20-4.21) on the full data set, then q(u) refitted
#              (collapsed optimum) at the SVGP's learned inducing inputs. Longer, better-extrapolating
#              lengthscales: on planar2_test it cuts GP-MPC's one-step prediction error (see README).
#              The training log/curve (gp_svgp_training.mcap) records the SVGP phase.
hyperparameters: exact_ml
exact_ml_iterations: 200  # L-BFGS iterations of the exact-GP hyperparameter fit
