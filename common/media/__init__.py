"""Frames and files: frame sources, MCAP recordings, the rendered view, Foxglove companions."""
