"""The progress bar of the long offline commands (identify, resim, campaign, analyze of many sessions)."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(desc: str, total: int | None = None, unit: str = "step") -> tqdm:
    """A bar on stderr, shown on a terminal only, so logs, pipes and --json output stay clean."""
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=None, leave=False)
