"""Plants: where the vehicle lives. MuJoCo is the primary one; the ODE plant is the cross-check."""
