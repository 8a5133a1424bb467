"""oomech.rom — POD reduced models of the full-order model (issue 5; not built yet)."""
