"""Process plumbing: logging, signals and exit codes of every main, child processes that
die with their parent, and the progress line."""
