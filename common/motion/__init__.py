"""How the robot moves: planar poses, the exact unicycle arc, odometry from velocities."""
