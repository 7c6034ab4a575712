"""Inspection results: the SQLite store and its exports."""
