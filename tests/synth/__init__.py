"""Tests of lipcal.synth."""
