"""Helpers with no knowledge of the pipeline (parallel maps)."""
