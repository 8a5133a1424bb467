"""oomech.calibration — calibration against measurements (surrogate search, FOM verification)
and fast parameter screening."""
