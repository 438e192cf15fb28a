"""Tests of lipcal.fit."""
