"""The slicing service: CLI, HTTP API, job store and workers around slicer_core."""
