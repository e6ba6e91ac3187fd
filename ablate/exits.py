"""A worker's exit codes, read by the pool that restarts it (ablate.pool) and the loops that end it."""

EXIT_IDLE = 0  # nothing left to do (or --max-jobs reached)
EXIT_RECYCLE = 75  # recycled itself after --recycle-after jobs: start a fresh one
EXIT_DISK_FULL = 74
EXIT_INTERRUPTED = 130
EXIT_ORPHANED = 129  # the pool that started it died
