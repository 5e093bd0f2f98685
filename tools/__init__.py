"""stereonav tools: the CLI dispatcher (``cli``) and the other subcommands in groups by
concern: ``run``, ``inspect``, ``record``, ``calibrate``, ``sim``, ``bench``."""
