# FITC sparse GP (Snelson & Ghahramani 2005; eqs. 4.23-4.24), one GP per output, all outputs batched in torch float64.
# Kernel hyperparameters AND inducing inputs maximise the FITC log marginal likelihood (collapsed: no q(u) parameters).
method: fitc
num_inducing: 20        # M~, number of inducing points per output
optimizer: lbfgs        # lbfgs (strong-Wolfe line search, stops on relative objective change) | adam (thesis-style)
iterations: 300         # maximum optimiser iterations (L-BFGS usually stops earlier; use ~2000 with adam)
learning_rate: 1.0      # L-BFGS initial step (use ~0.05 with adam)
tolerance: 1.0e-9       # L-BFGS stop: |f_k - f_{k-1}| <= tolerance * max(1, |f_k|)
batch_size: 128         # unused (full-batch objective)
noise_std_floor: 1.0e-4 # lower bound on the noise std sigma_n (original target units)
jitter: 1.0e-6          # added to K_uu, relative to the signal variance
init_inducing: kmeans   # kmeans | random (seeded subset of the training inputs)
log_every: 1            # record the training curve every this many iterations
device: cpu             # torch device (cpu; cuda only where available)
