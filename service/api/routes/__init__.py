"""One router per resource: jobs, their results, and the operational endpoints."""
