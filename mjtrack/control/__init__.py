"""The control law of Section 3 and its parameters."""
