# Global ridge regression: every training pattern a centre, one λ re-estimated by GCV.
method: grr
radii: ${robot.fdi.radii}
auto_radius: 1.0   # radii: auto → this multiple of each feature's std on the fault-free training patterns
radius_scale: 1.0
labels: onset      # RBFN targets from each fault's onset (the paper's); effect: from where it shows
basis: cauchy
bias: true         # the paper's unit h_0 = 1 (eq. 4 sums from j = 0)
lam_init: null
max_iter: 100
tol: 1.0e-08
