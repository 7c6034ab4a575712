"""Property-based fuzzing of every parser of the cell (issue 19, section 3; docs/reliability.md)."""
