"""File I/O: atomic writes, TOML loading with located errors, the data directory."""
