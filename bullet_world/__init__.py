"""The PyBullet world: the simulated twin of the paper's experiment, on the LCM channel contract."""
