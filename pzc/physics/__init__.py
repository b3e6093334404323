"""Physics on plain numbers, below the semantic stage: the recovery loop (thesis eqs
3.3-3.11) and sampling (ZOH and its inverse). Nothing here knows the language or a task."""
