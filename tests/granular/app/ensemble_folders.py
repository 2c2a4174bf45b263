"""What the ensemble tests read of an ensemble's folder."""
from __future__ import annotations

import json
from pathlib import Path


def finished_members(out: Path) -> list[str]:
    """The members whose run.json says finished (one being replaced is skipped)."""
    found = []
    for record in sorted(out.glob("member_*/run.json")):
        try:
            if json.loads(record.read_text()).get("state") == "finished":
                found.append(record.parent.name)
        except ValueError:          # being replaced
            pass
    return found
