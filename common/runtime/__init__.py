"""Process plumbing: logging, signals and exit codes of every main, child processes that
die with their parent, the progress line, and the launcher of pipeline files."""
