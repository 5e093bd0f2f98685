"""The published method (docs/method.md): stereo, three-window traversability, fuzzy decision."""
