"""Sub-commands of the `studio` CLI, one module each (add_parser + run)."""
