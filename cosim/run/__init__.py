"""One run: building its objects from a scenario and a seed, executing it, isolating it in a child process."""
