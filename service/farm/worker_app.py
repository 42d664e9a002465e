"""A module-level Celery app from the environment, for the ``celery`` command itself.

``celery -A service.farm.worker_app:app inspect ping`` (the farm's worker healthcheck);
``slicer worker`` builds the same app.
"""

from __future__ import annotations

from service.farm.app import create_celery
from service.settings import Settings

app = create_celery(Settings())
