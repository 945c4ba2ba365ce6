# RBFN centres by Forward Selection with orthogonal least squares among the training patterns.
method: fs
radii: ${robot.fdi.radii}
auto_radius: 1.0   # radii: auto → this multiple of each feature's std on the fault-free training patterns
radius_scale: 1.0
labels: onset      # RBFN targets from each fault's onset (the paper's); effect: from where it shows
basis: cauchy
bias: true         # the paper's unit h_0 = 1 (eq. 4 sums from j = 0)
criterion: gcv     # threshold | gcv | uev | fpe | bic (Orr's 2-step rule for the criteria)
rho: 0.01          # threshold criterion: stop when 1 − ΣERR < rho
max_centers: null  # cap on the number of centres (null: the number of patterns)
