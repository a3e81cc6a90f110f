"""Scenario files: loading, validation, overrides."""
