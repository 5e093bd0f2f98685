"""A simulated robot for closed-loop tests: JSON worlds, stereo rendering, unicycle motion."""
