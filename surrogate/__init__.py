"""oomech.surrogate — neural surrogate of force and volume responses (issue 6; not built yet)."""
