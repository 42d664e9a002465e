"""Workers: a supervisor that runs each job in its own process."""
