"""Robot agent processes: route from assignment, motion, proximity yielding."""
