# Any serial arm from its URDF:  python scripts/train.py +robot=urdf robot.urdf=PATH [robot.KEY=VALUE ...]
# Every null below (and `radii: auto`) is derived from the URDF at run time by fdi/sim/derive.py, which
# says how; a value you set wins (e.g. robot.fdi.joints=[1,2], robot.controller.torque_limits=[...]).
# The rest are the Puma preset's settings (conf/robot/puma560.yaml). docs/robots.md has a worked example.
urdf: ???                # path of the URDF; fdi's motor model <stem>.json beside it is read when present
name: ${fdi.stem:${.urdf}}   # label (run directory, detector): the URDF's file name without .urdf
tip: null                # link the arm ends at (null: the end of the chain with the most moving joints)
fixed_joints: null       # {joint: value} held still (null: gripper joints and other branches, at 0)
dt: 0.01                 # 100 Hz
substeps: 4              # RK4 step 2.5 ms
coulomb_velocity: 0.05   # tanh smoothing of Coulomb friction (rad/s)

reference:               # quintic point-to-point, at rest at both ends, then holding the goal
  duration: 3.0
  margin: null           # rad kept from the joint limits (null: 0.3, less on short joints)
  min_displacement: null # rad per joint (null: 0.8, less where the range is short)
  max_displacement: null # rad per joint (null: 2.6, less where the range or velocity limit is short)

controller:              # computed torque on the nominal model
  kp: null               # null: (0.1/dt)² = 100, critically damped
  kd: null               # null: 0.2/dt = 20
  torque_limits: null    # null: the URDF's <limit effort>; 2 × the torque the motions need where none
  feedback: noise_free
  nominal: {mass_scale: 1.0, perturbation: 0.0, seed: 0, friction: true}   # exact model

noise: {q: 0.0, qd: 0.0}

faults: null             # null: free-swinging, then locked, for each monitored joint

data:                    # the Puma preset's data sets (conditions null: every fault, then none), with
                         # joint stops: a falling link, or one it pushes, stops at its joint limits
  mlp:
    trajectories: 810
    samples: 10
    conditions: [none]
    window: [20, 280]
    dither: null         # N·m (null: 2 rad/s² × each joint's mean M_ii)
    joint_stops: true
  rbf_train:
    trajectories: 15
    samples: 12
    conditions: null
    window: [60, 228]
    onset: 0
    joint_stops: true
  rbf_test: &rbf_test
    trajectories: 30
    samples: 15
    conditions: null
    window: [60, 225]
    onset: 5
    joint_stops: true
  rbf_val: *rbf_test    # the test protocol on its own seed stream: settings are chosen on it

fdi:
  joints: null           # monitored joints (null: the first three moving joints)
  n_consecutive: 3
  radii: auto            # auto: rbf.auto_radius × each feature's std on the RBFN's fault-free training patterns
  mlp_hidden: null       # null: 29 per 3 monitored joints (the Puma preset's), in proportion
  mlp_steps: 8000
