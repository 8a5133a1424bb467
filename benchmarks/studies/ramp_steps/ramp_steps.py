"""Study (2026-12-22): is the hold's time error made on the ramp?

The coarse compression relaxation, implicit fibre update (2 sub-steps), against the same
Richardson reference as time_settings.py (rebuilt here): finer ramp steps (Stepping.max_delta_step),
a smaller first hold step, with and without the local-error control. Prints one line per setting.

    python benchmarks/studies/ramp_steps/ramp_steps.py
"""
import logging
import time

import numpy as np

logging.getLogger("skfem").setLevel(logging.WARNING)
from oomech.fom.simulate import simulate
from oomech.fom.solver import Stepping, bisected

ref_tab = {"viscous_scheme": "implicit", "viscous_substeps": 2}
# rebuild the same Richardson reference as benchmarks/studies/time_settings/time_settings.py
grid = bisected(bisected(simulate("compression", "relaxation", mesh="coarse", solver=ref_tab).step_time.values[1:]))
L = []
for _ in range(3):
    L.append(simulate("compression", "relaxation", mesh="coarse", solver=ref_tab, step_times=grid)); grid = bisected(grid)
RF = 2 * L[2].force.values - L[1].force.values; RV = 2 * L[2].volume_zp.values - L[1].volume_zp.values
t = L[0].time.values; peak = np.abs(RF).max()
for mds, hold0, tol in [(0.005, 0.05, None), (0.005, 0.01, None), (0.01, 0.05, 0.5), (0.005, 0.05, 0.5)]:
    st = Stepping(max_delta_step=mds, dt_hold_initial=hold0)
    tab = dict(ref_tab) | ({} if tol is None else {"force_tol": tol, "volume_tol": tol * 1e-3})
    t0 = time.process_time(); ds = simulate("compression", "relaxation", mesh="coarse", solver=tab, stepping=st); c = time.process_time() - t0
    dF = np.interp(t, ds.time.values, ds.force.values) - RF; dV = np.interp(t, ds.time.values, ds.volume_zp.values) - RV
    print(mds, hold0, tol, ds.step_time.size - 1, "cpu %.1f F%% %.3f at %.1f V %.3f" % (c, 100*np.abs(dF).max()/peak, t[np.argmax(np.abs(dF))], 100*np.abs(dV).max()), flush=True)
