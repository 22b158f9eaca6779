"""Env plugins, demo recorders and task splits."""
