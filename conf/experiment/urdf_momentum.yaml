# @package _global_
# Any serial arm from its URDF, with the generalized-momentum observer's residual instead of the
# paper's MLP (docs/robots.md section 4):   python scripts/train.py experiment=urdf_momentum robot.urdf=PATH
# The observer needs no training and no motor model beyond the URDF's; the paper's MLP learns an
# arm without armature poorly (the UR5: 62 % missed). The robot's own test runs (rbf_test) carry the
# sensor noise below. Settings were chosen on the UR5's validation split (rbf_val) at seeds 0, 6, 7.
defaults:
  - /robot: urdf
  - override /residual: momentum
  - override /rbf: fs

run_name: urdf_momentum_${robot.name}   # outputs/runs/urdf_momentum_<robot>/<time>/

robot:
  noise: {q: 1.0e-6, qd: 1.0e-4}   # variances: σ_q = 1e-3 rad, σ_q̇ = 1e-2 rad/s; without noise the
                                   # fault-free residual's spread, the inputs' unit, is near zero
  data:
    rbf_train:
      trajectories: 120            # the catalogue's faults vary with the pose: 15 leave gaps

residual:
  gain: 100.0                      # bandwidth 1/s: 63 % of a torque step within one 10 ms sample
  radii: [10.0, 5.0]               # residual, velocity radii in standard deviations: fault torques
                                   # reach 100 × the fault-free residual's spread

rbf:
  max_centers: 150                 # GCV alone picks up to 600 and overfits on some seeds

detector:
  calibration: {enabled: true, false_alarm_rate: 0.05}   # on rbf_val's fault-free time
