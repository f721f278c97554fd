"""Running a flight: the in-process lockstep loop (run), one simulator step as the link
carries it (simstep), the simulator process on UDP (process), the result (result)."""
