"""Verification problems with known answers (known answers 1 and 4)."""
