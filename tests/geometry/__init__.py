"""Tests of proute.geometry."""
