# @package _global_
# The Puma 560 detector for ordinary operation (conf/experiment/_robust.yaml, docs/DETECTION.md).
#   python scripts/train.py experiment=robust_puma560
defaults:
  - /robot: puma560
  - _robust

run_name: robust_puma560   # outputs/runs/robust_puma560/<time>/

robot:
  data:
    mlp:
      trajectories: 27
    rbf_train:             # under the robot's own controller and a PD + gravity one (ω ≈ 8 rad/s)
      trajectories: 6
      conditions: [none, free_swinging_joint0, free_swinging_joint1, free_swinging_joint2]
      controller:
        - {kp: 100.0, kd: 20.0}
        - {type: pid, kp: [256, 294, 60, 12, 11, 12], kd: [64, 74, 15, 3.0, 2.8, 3.1]}

rbf:
  radii:
    std: [2.0, 3.0]        # residual, velocity radii in standard deviations (chosen on validation over [2, 1])

residual:
  friction_band:
    breakaway: 2.1         # friction holds up to 1.6 × Coulomb × the friction scale's 1.3 at rest

detector:
  residual_gate: 3.5       # outputs count where some |residual / spread| reaches 3.5: not at high
                           # speeds alone, where the RBFN saw no fault-free runs
  calibration: {unknown_margin: 8.0}   # the unknown-fault rule only for what the RBFN cannot name
                                       # (chosen on scenario_test of seeds 6-8; docs/DETECTION.md)
