"""Test-only helpers shared by several test files and by the long-running trial scripts (never imported by bgr)."""
