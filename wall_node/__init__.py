"""wall_node: see the README."""
