"""Suite-wide settings: in CI (``CI`` set), hypothesis runs derandomized, so a landing's
run explores exactly what was run before it was submitted; locally each run explores anew."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
