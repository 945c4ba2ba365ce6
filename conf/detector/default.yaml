# The decision rule (fdi/detect/rule.py): a fault is declared after `n_consecutive` outputs of its
# RBFN unit above `threshold`, on the residuals of the monitored `joints`. A robot's file (conf/robot/)
# picks its own detector/<robot>.yaml, which sets the two robot-specific keys.
joints: ???        # monitored joints (0-based)
n_consecutive: ???
threshold: 0.5     # an output above it counts towards the N-consecutive rule (calibrated: the lowest allowed)
residual_gate: null   # or g: the outputs count only where some monitored joint's |residual / spread|
                      # reaches g (a fault must show in the residual; fdi/detect/rule.py)
calibration:       # thresholds from the validation split's fault-free runs (fdi/evaluate/calibrate.py)
  enabled: false
  false_alarm_rate: 0.0   # share of those runs allowed a false alarm
  unknown_margin: null    # the unknown-fault rule (a large residual the RBFN does not recognise is
                          # declared unknown_joint<j>): margin × those runs' largest sustained
                          # |residual input|; null: no such rule
unknown_consecutive: null  # patterns the unknown-fault rule waits (null: n_consecutive); more gives the
                           # RBFN that long to name a catalogue fault first
