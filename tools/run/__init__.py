"""Running stereonav: the demo, the laptop side, the certificates of a deployment."""
