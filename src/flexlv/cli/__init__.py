"""Command line (edge layer)."""
