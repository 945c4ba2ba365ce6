# @package _global_
# The two-link arm detector for ordinary operation (docs/DETECTION.md): the generalized-momentum
# observer's residual, an RBFN trained on whole runs with faults from any onset, thresholds
# calibrated on fault-free validation time, the unknown-fault rule; evaluated on the realistic
# scenario.   python scripts/train.py experiment=robust_twolink
# Settings were chosen on the validation split (scenario_val: its own seeds and controllers) at
# seeds 0, 6, 7; scenario_test (other controllers, faults outside the catalogue) is reported and
# chosen on by nothing.
defaults:
  - /robot: twolink
  - override /residual: momentum
  - override /rbf: som

run_name: robust_twolink   # outputs/runs/robust_twolink/<time>/

robot:
  data:
    mlp:                   # the learned generators' fault-free data (residual=mlp|hybrid): whole runs
      trajectories: 10     # as in the scenario, the training controllers, the robot's dither
      samples: 300
      window: 0
      motion: ${robot.data.scenario_test.motion}
      noise: ${robot.data.scenario_test.noise}
      plant: ${robot.data.scenario_test.plant}
      controller: ${robot.data.rbf_train.controller}
    rbf_train:             # whole 3 s runs as in the scenario, the catalogue's faults from any onset,
      trajectories: 8      # under the robot's own controller and a PD + gravity one (ω ≈ 9 rad/s)
      samples: 300
      window: 0            # whole runs
      motion: ${robot.data.scenario_test.motion}
      noise: ${robot.data.scenario_test.noise}
      plant: ${robot.data.scenario_test.plant}
      onset: [0, 270]
      joint_stops: true
      conditions: [none, locked_joint0, locked_joint1]
      controller:
        - {kp: 100.0, kd: 20.0}
        - {type: pid, kp: [84, 34], kd: [19, 7.5]}
    scenario_val:
      trajectories: 20     # 20 fault-free runs for the calibration

residual:
  gain: 100.0              # observer bandwidth 1/s: 63 % of a torque step within one 10 ms sample
  radii: [2.0, 1.0]        # residual, velocity radii in standard deviations (chosen on validation: [2, 3] did worse)

rbf:
  labels: effect           # a fault is a target from where it changes the motion
  prune_distance: 1.0      # merge SOM centres closer than one radius (at 0.1: ~4000 centres, minutes)

detector:
  calibration: {enabled: true, false_alarm_rate: 0.0, unknown_margin: 1.5}

evaluation:
  validation: scenario_val
  test: [scenario_test]
