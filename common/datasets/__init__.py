"""Data with ground truth: synthetic scenes, the bundled sample, Middlebury-style scores."""
