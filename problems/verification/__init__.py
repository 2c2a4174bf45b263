"""Verification problems with known answers (SPEC known answers 1 and 4)."""
