"""Plans: what the interpreter executes, segment by segment, and their set-point trajectories."""
