"""``python -m service.cli``."""

from service.cli import console

console()
