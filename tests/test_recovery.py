"""Parameter recovery with the committed reference surrogate and the FOM (issue 7, item 7):
data synthesised by the FOM at known parameters (not Table 1) with sensor noise; the
identifiable parameters are recovered within their reported uncertainty and the
FOM-verified fit has R^2 >= 0.99 on force and ZP volume."""
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SUR = ROOT / "datasets" / "reference" / "surrogate.npz"


@pytest.mark.skipif(not SUR.exists(), reason="the reference surrogate is not committed yet")
def test_parameter_recovery_is_fom_verified():
    from oomech.calibration import targets, workflow
    from oomech.datasets import synth
    from oomech.fom.parameters import Parameters
    from oomech.pipeline import TRUTH
    from oomech.surrogate import modelfile

    sur = modelfile.load(SUR)
    spec = synth.SynthSpec(n_specimens=1, case="compression", protocol="relaxation", mesh="coarse", seed=5,
                           scatter=(), D_sd=0.0, t_zp_sd=0.0, force_noise_uN=0.2)
    meas, _ = synth.generate(spec, truth=Parameters(TRUTH))
    res = workflow.run(sur, [targets.from_measurement(meas)], verify="fom", mesh="coarse", max_refine=2)
    q = res.verification.quality_fom["compression_relaxation"]
    assert q["r2_force"] >= 0.99 and q["r2_volume_zp"] >= 0.99, q
    ident = [e for e in res.estimates if e.status == "identifiable"]
    assert ident, [(e.name, e.status) for e in res.estimates]
    for e in ident:
        assert abs(np.log(res.values[e.name] / TRUTH[e.name])) <= 1.96 * e.sd_log + 1e-12, (e, TRUTH[e.name])
