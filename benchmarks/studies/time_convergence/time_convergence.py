"""Study (2026-12-22): is the FOM time error first order, and where does it sit?

The coarse compression relaxation with the implicit fibre update (2 sub-steps): the default
step grid bisected 1-4 times; prints the difference of each level to the one before (max |dF|
over F_peak, on the ramp and in the hold, and max |dV_ZP|) and where it is largest.

    python benchmarks/studies/time_convergence/time_convergence.py compression relaxation coarse 2
"""
import logging
import sys
import time

import numpy as np

logging.getLogger("skfem").setLevel(logging.WARNING)
from oomech.fom.simulate import simulate
from oomech.fom.solver import bisected

case, prot, mesh, m = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
scheme = {"viscous_scheme": "implicit"}
base = simulate(case, prot, mesh=mesh, solver=scheme | {"viscous_substeps": m})
G = base.step_time.values[1:]
prev = base
t = base.time.values
tramp = float(base.attrs["protocol_times"][1])
for k in range(4):
    G = bisected(G)
    t0 = time.process_time()
    ds = simulate(case, prot, mesh=mesh, solver=scheme | {"viscous_substeps": m}, step_times=G)
    c = time.process_time() - t0
    dF = ds.force.values - prev.force.values; dV = ds.volume_zp.values - prev.volume_zp.values
    peak = np.abs(ds.force.values).max()
    i = np.argmax(np.abs(dF)); j = np.argmax(np.abs(dV))
    ramp = t <= tramp
    print("steps %5d cpu %6.1f  dF max %.3f%% at t=%.1f (ramp max %.3f%%, hold max %.3f%%)  dV max %.3f pp at t=%.1f" % (
        G.size, c, 100*np.abs(dF).max()/peak, t[i], 100*np.abs(dF[ramp]).max()/peak, 100*np.abs(dF[~ramp]).max()/peak, 100*np.abs(dV).max(), t[j]), flush=True)
    prev = ds
