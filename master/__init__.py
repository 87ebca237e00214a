"""master: see the README."""
