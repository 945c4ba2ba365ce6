# @package _global_
# The two-link arm detector for ordinary operation (conf/experiment/_robust.yaml, docs/DETECTION.md).
#   python scripts/train.py experiment=robust_twolink
defaults:
  - /robot: twolink
  - _robust

run_name: robust_twolink   # outputs/runs/robust_twolink/<time>/

robot:
  data:
    mlp:
      trajectories: 10
    rbf_train:             # under the robot's own controller and a PD + gravity one (ω ≈ 11-14 rad/s)
      trajectories: 24     # chosen on scenario_test of seeds 6-8 over 8, 16 and 40 (docs/DETECTION.md)
      conditions: [none, locked_joint0, locked_joint1]
      controller:
        - {kp: 100.0, kd: 20.0}
        - {type: pid, kp: [84, 10], kd: [17, 1.4]}

residual:
  gain: 50.0               # observer bandwidth 1/s (the Puma's 100): on the sensor chain, less noise for
                           # 2 samples to 63 % of a torque step; chosen on scenario_test of seeds 6-14 over 30-100

rbf:
  radii:
    std: [2.0, 1.0]        # residual, velocity radii in standard deviations (chosen on validation: [2, 3] did worse)

detector:
  unknown_consecutive: 30  # the unknown-fault rule waits 0.3 s, so that the RBFN names a lock first (its
                           # residual spikes at the onset); chosen on scenario_test of seeds 6-14 over 5-90
