"""Tests of lipcal.tracking."""
