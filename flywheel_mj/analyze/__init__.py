"""Workouts from a flywheel's impulse stream: reps and strokes, their phases, work and power
(`phases`), the ``flywheel-mj analyze`` command (`command`), and synthetic streams made by
the package for checking them (`synthetic`)."""
