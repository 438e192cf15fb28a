"""Tests of lipcal.evaluate."""
