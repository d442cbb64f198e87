"""Configuration: the scenario dataclasses and their strict construction from TOML."""
