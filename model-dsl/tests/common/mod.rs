//! What the hostile-input tests share.

/// A valid model, one body turning about N3 with an input torque, that the
/// hostile cases extend or corrupt.
pub(crate) const ONE_BODY: &str = "\
newtonian N
bodies A
points O
constants L = 1 m, M = 2 kg, I1 : kg*m^2 = 0.1
coordinates Q
speeds U
specified T : N*m
mass A = M
inertia A, I1, I1, I1
simprot(N, A, 3, Q)
Q' = U
P_O_AO> = L*A1>
torque(N/A, T*N3>)
";
