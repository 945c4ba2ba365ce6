# Any serial arm from its URDF:  python scripts/train.py +robot=urdf robot.urdf=PATH [robot.KEY=VALUE ...]
# Every null below (and `radii: auto`) is derived from the URDF at run time by fdi/datasets/derive.py, which
# says how; a value you set wins (e.g. robot.fdi.joints=[1,2], robot.controller.torque_limits=[...]).
# The rest are the Puma preset's settings (conf/robot/puma560.yaml). docs/robots.md has a worked example.
urdf: ???                # path of the URDF; fdi's motor model <stem>.json beside it is read when present
name: ${fdi.stem:${.urdf}}   # label (run directory, detector): the URDF's file name without .urdf
tip: null                # link the arm ends at (null: the end of the chain with the most moving joints)
fixed_joints: null       # {joint: value} held still (null: gripper joints and other branches, at 0)
armature: true           # the plant's motor model: armature from fdi's parameter file beside the URDF (none without)
friction: true           # joint friction: that file's, else the URDF's <dynamics damping friction>; false: none
dt: 0.01                 # 100 Hz
substeps: null           # RK4 steps per sample (null: 4, of 2.5 ms, or more where the friction is stiff)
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
    recording: null
    trajectories: 810
    samples: 10
    conditions: [none]
    window: [20, 280]
    dither: null         # N·m (null: 2 rad/s² × each joint's mean M_ii)
    joint_stops: true
  rbf_train:
    recording: null
    trajectories: 15
    samples: 12
    conditions: null
    window: [60, 228]
    onset: 0
    joint_stops: true
  rbf_test: &rbf_test
    recording: null
    trajectories: 30
    samples: 15
    conditions: null
    window: [60, 225]
    onset: 5
    joint_stops: true
  rbf_val: *rbf_test    # the test protocol on its own seed stream: settings are chosen on it
  # The realistic scenario (docs/simulation.md), as the Puma preset's: whole 3 s runs, two rest-to-rest
  # segments after holds, sensor noise, a plant whose last link and friction differ from the model,
  # computed-torque controllers the other splits do not use, the catalogue's faults and losses of
  # effectiveness outside it from an onset anywhere. scenario_val: its own seeds and controllers.
  scenario_test:
    recording: null
    trajectories: 12
    samples: 300
    motion: &urdf_motion {segments: 2, duration: [0.6, 0.9], hold: [0.1, 0.5],
                          max_displacement: null, min_displacement: null}   # null: 1.0 / 0.2 rad, or less
    noise: &urdf_noise {q: 1.0e-6, qd: 1.0e-4}
    plant: &urdf_plant {payload: [0.8, 1.2], friction_scale: [0.7, 1.3]}
    onset: [0, 270]
    joint_stops: true
    conditions: &urdf_conditions   # catalogue: every fault of the catalogue
      - none
      - catalogue
      - {type: loss_of_effectiveness, joint: 1, rho: 0.3}
      - {type: loss_of_effectiveness, joint: 2, rho: 0.7}
    controller:
      - {kp: 64.0, kd: 16.0, nominal: {friction: false}}             # ω = 8 rad/s, no friction feedforward
      - {kp: 196.0, kd: 28.0, nominal: {perturbation: 0.1, seed: 1}}  # ω = 14, a model 10 % off
  scenario_val:
    recording: null
    trajectories: 8
    samples: 300
    motion: *urdf_motion
    noise: *urdf_noise
    plant: *urdf_plant
    onset: [0, 270]
    joint_stops: true
    conditions: *urdf_conditions
    controller:
      - {kp: 144.0, kd: 24.0}                                          # ω = 12
      - {kp: 81.0, kd: 18.0, nominal: {mass_scale: 0.9}}               # ω = 9, masses 10 % low

fdi:
  joints: null           # monitored joints (null: the first three moving joints)
  n_consecutive: 3
  radii: auto            # auto: rbf.auto_radius × each feature's std on the RBFN's fault-free training patterns
  mlp_hidden: null       # null: 29 per 3 monitored joints (the Puma preset's), in proportion
  mlp_steps: 8000
