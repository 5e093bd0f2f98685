"""Calibration: checkerboards to a calibration file, the file to rectified views, and the
drift check that says whether a running pair is still rectified."""
