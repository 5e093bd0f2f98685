"""Calibrating the rig and checking that a pair is still rectified."""
