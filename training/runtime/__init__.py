"""Runtime services for long jobs: atomic writes, interrupt handling, worker thread settings."""
