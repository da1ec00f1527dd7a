"""Driver for the real robot: FireFly2 camera (libdc1394) and kicking device (serial), on the LCM channel contract."""
