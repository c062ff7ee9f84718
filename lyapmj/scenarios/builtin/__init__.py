"""Built-in scenarios: one TOML file per thesis table."""
