"""stereonav tools: the CLI dispatcher, benchmarks, evaluation, synthesis, recording, viewing."""
