"""Slots of the int64 header of `MomentumStepProgram`'s packed arrays, which `momentum_kernel`
reads: in a module of their own so that neither imports the other for them.

Header: sizes and flags, then the offsets of the float64 sections (F_*), then of the int64 ones (I_*).
"""

DOF, N, K, CENTERS, N_CONSECUTIVE, CAUCHY, BAND, UNKNOWN, NEEDS_NOVELTY, UNKNOWN_CONSECUTIVE = range(10)
(F_WORLD, F_JOINTS, F_DECAY, F_SETTINGS, F_REST, F_MOTION, F_A, F_CENTERS, F_WEIGHTS, F_NOVELTY_MAP,
 F_SAMPLE, F_TERMS, F_OBSERVER, F_SCORES, F_NOVELTY, F_V, F_A_EXT, F_Z) = range(10, 28)
I_TREE, I_MONITORED, I_STATE, I_RUNS = range(28, 32)
HEADER = 32
# the header's BAND: the friction band's mode
NO_BAND, DEADZONE, SCALE = 0, 1, 2
# the F_SETTINGS section: dt, threshold, unknown threshold (inf: none), residual gate (0: none), band velocity
DT, THRESHOLD, UNKNOWN_THRESHOLD, RESIDUAL_GATE, BAND_VELOCITY = range(5)
# the I_STATE section, as `MLPStepProgram.state` (its parity slot unused)
PREVIOUS_OK, STARTED, SAMPLES, UNASSESSED = 1, 2, 3, 4
STATE = 5
