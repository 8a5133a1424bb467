"""oomech.datasets — sampled FOM campaigns and synthetic experiments (issue 4; not built yet)."""
