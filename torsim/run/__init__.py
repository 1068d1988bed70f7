"""One run: the Simulation (build, solve, columns), the preStep control loop (sampler.py), the
coupling of contact and drive train (coupling.py, compiled in native/) and the Result."""
