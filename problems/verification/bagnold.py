"""Bagnold's steady profile without side walls (known answer 1).  The
formula is the model's own (:mod:`problems.granular.model.bagnold`): verification
problems build on the model, never the other way round."""
from __future__ import annotations

from problems.granular.model.bagnold import bagnold_profile

__all__ = ["bagnold_profile"]
