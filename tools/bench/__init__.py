"""Measuring: stereo and pipeline benchmarks, link bandwidth, scores against ground truth,
synthetic scenes."""
