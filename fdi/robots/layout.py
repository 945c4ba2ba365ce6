"""Column offsets of the per-joint constants that `compiled.pack` writes and `kernels` read, in a
module of their own so that neither imports the other for them."""

# E_tree (9, row-major), r_tree (3), m, h (3), I about the origin (9), armature, viscous, Coulomb (2),
# static friction (2, the breakaway levels [q̇ > 0, q̇ < 0]), Stribeck velocity
ROTATION, POSITION, MASS, ARMATURE, VISCOUS, COULOMB, STATIC, STRIBECK = 0, 9, 12, 25, 26, 27, 29, 31
WIDTH = 32
