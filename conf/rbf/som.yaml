# RBFN centres by the paper's per-class Kohonen SOM (eqs. 9-10), weights by least squares (eq. 8).
method: som
radii: ${robot.fdi.radii}  # diag R: residual then velocity of each monitored joint
auto_radius: 1.0   # radii: auto → this multiple of each feature's std on the fault-free training patterns
radius_scale: 1.0          # multiplies every radius (for sweeps)
labels: onset      # RBFN targets from each fault's onset (the paper's); effect: from where it shows
basis: cauchy
bias: true         # the paper's unit h_0 = 1 (eq. 4 sums from j = 0)
t_max: null                # presentations per class (null: 10 × the largest class)
alpha0: 0.5                # learning rate α(t): alpha0 → alpha_end on alpha_schedule
alpha_end: 0.01
alpha_schedule: linear     # linear | exponential | inverse_time
sigma0: 0.5                # neighbourhood σ(t), in R-scaled units: sigma0 → sigma_end
sigma_end: 0.1
sigma_schedule: linear
prune_distance: 0.1        # merge centres closer than this (R-scaled units)
seed: ${seed}
