"""The HTTP API: one router per resource under ``/v1``, problem+json errors."""
