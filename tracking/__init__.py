"""tracking: see the README."""
