"""Test-only fault hooks of the job process, honoured only when ``test_hooks`` is on."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class FaultHooks:
    """Faults to inject into a job process, parsed from ``die-always,slow:0.2`` style text.

    - ``die-always``: SIGKILL itself at its first layer, on every attempt;
    - ``die-once``: the same on the first attempt only;
    - ``slow:S``: sleep S seconds after every layer (to kill or cancel mid-job).
    """

    die_always: bool = False
    die_once: bool = False
    layer_sleep_s: float = 0.0

    @classmethod
    def parse(cls, text: str | None) -> FaultHooks:
        """Parse the hook text (``None`` or ``""``: no hooks); ValueError on unknown hooks."""
        die_always = die_once = False
        sleep = 0.0
        for item in filter(None, (part.strip() for part in (text or "").split(","))):
            if item == "die-always":
                die_always = True
            elif item == "die-once":
                die_once = True
            elif item.startswith("slow:"):
                sleep = float(item.removeprefix("slow:"))
            else:
                raise ValueError(f"unknown test hook {item!r}")
        return cls(die_always=die_always, die_once=die_once, layer_sleep_s=sleep)

    def on_layer(self, attempt: int, layers_done: int) -> None:
        """Called by the progress callback after each layer."""
        if layers_done >= 1 and (self.die_always or (self.die_once and attempt == 1)):
            os.kill(os.getpid(), signal.SIGKILL)
        if self.layer_sleep_s and layers_done >= 1:
            time.sleep(self.layer_sleep_s)
