"""Exact solutions the scenes are measured against, and the error norms."""
