"""oomech.discrepancy — find where model and data disagree and name the missing effect (issue 8; not built yet)."""
