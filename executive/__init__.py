"""Imperative shell of bcov-mission: CLI, Zenoh bus, supervisor, recorder."""
