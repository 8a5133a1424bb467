"""oomech.reports — figures, tables and reports built from result Datasets."""
