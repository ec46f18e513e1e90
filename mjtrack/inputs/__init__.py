"""The input files: a scenario's schema and overrides, TOML reading, the shipped files, and provenance."""
