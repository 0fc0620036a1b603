"""The simulated valve bench: plant models (pure numerics) and the bench as a CAN node."""
