# @package _global_
# What the detectors for ordinary operation share (docs/DETECTION.md), under a robot's preset
# (robust_puma560, robust_twolink): the generalized-momentum observer's residual with the friction
# band, an RBFN trained on whole runs with faults from any onset, thresholds calibrated on
# fault-free validation time, the unknown-fault rule and the residual gate; evaluated on the
# realistic scenario. Settings were chosen on the validation split (scenario_val: its own seeds
# and controllers); scenario_test (other controllers, faults outside the catalogue) is reported.
defaults:
  - override /residual: momentum
  - override /rbf: som

robot:
  data:
    mlp:                   # the learned generators' fault-free data (residual=mlp|hybrid): whole runs
      samples: 300         # as in the scenario, the training controllers, the robot's dither
      window: 0
      motion: ${robot.data.scenario_test.motion}
      noise: ${robot.data.scenario_test.noise}
      sensors: ${robot.data.scenario_test.sensors}
      plant: ${robot.data.scenario_test.plant}
      controller: ${robot.data.rbf_train.controller}
    rbf_train:             # whole 3 s runs as in the scenario, the catalogue's faults from any onset
      samples: 300
      window: 0            # whole runs
      motion: ${robot.data.scenario_test.motion}
      noise: ${robot.data.scenario_test.noise}
      sensors: ${robot.data.scenario_test.sensors}
      plant: ${robot.data.scenario_test.plant}
      onset: [0, 270]
      joint_stops: true
    scenario_val:
      trajectories: 20     # 20 fault-free runs for the calibration

residual:
  gain: 100.0              # observer bandwidth 1/s: 63 % of a torque step within one 10 ms sample
  friction_band:
    mode: scale            # the residual divided by its fault-free spread at that speed (chosen on
                           # validation over deadzone and none)

rbf:
  labels: effect           # a fault is a target from where it changes the motion
  prune_distance: 1.0      # merge SOM centres closer than one radius (at 0.1: ~4000 centres)

detector:
  calibration: {enabled: true, false_alarm_rate: 0.0, unknown_margin: 1.5}

evaluation:
  validation: scenario_val
  test: [scenario_test]
