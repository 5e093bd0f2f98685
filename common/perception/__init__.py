"""What the robot's surroundings are, in metres: planar scans from disparity maps."""
