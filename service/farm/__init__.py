"""Scale-out: Celery workers over a broker; the job store stays the source of truth."""
