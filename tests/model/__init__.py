"""Tests of lipcal.model."""
