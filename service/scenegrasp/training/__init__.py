"""Training both networks: data synthesis in shards (local processes or Ray), the training loops and their model cards."""
