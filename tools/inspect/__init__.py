"""Looking at a running or recorded bus: echo, status, view (recorded and live), Foxglove, plots,
one pair's disparity."""
