"""Tests of proute.game beyond tests/test_game.py (issue 19: the default grid)."""
