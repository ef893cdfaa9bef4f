"""Thin plotting functions (edge layer): they take result tables and return figures."""
