"""Shared hypernetwork core."""
