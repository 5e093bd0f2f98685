"""stereonav library: algorithms, messages, Zenoh helpers (imports nothing above it)."""
