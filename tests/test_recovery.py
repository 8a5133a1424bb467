"""Parameter recovery with the committed reference surrogate and the FOM (issue 7, item 7):
data synthesised by the FOM at known parameters (not Table 1) with sensor noise, volumes
measured on pixelised images; the FOM-verified fit reaches R^2 >= 0.99 on force and ZP
volume and the identifiable parameters come back close to the truth."""
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SUR = ROOT / "datasets" / "reference" / "surrogate.npz"


@pytest.fixture(scope="module")
def recovered():
    from oomech.calibration import targets, workflow
    from oomech.datasets import synth
    from oomech.fom.parameters import Parameters
    from oomech.pipeline import TRUTH
    from oomech.surrogate import modelfile

    from oomech.surrogate.model import fom_solver

    sur = modelfile.load(SUR)
    # data and verification from the FOM the surrogate learned (its campaign's solver at
    # the FOM revision that made it), so that the check is of the recovery, not of the model
    solver = fom_solver(sur.meta)
    spec = synth.SynthSpec(n_specimens=1, case="compression", protocol="relaxation", mesh="coarse", seed=5,
                           scatter=(), D_sd=0.0, t_zp_sd=0.0, force_noise_uN=0.2, solver=tuple(sorted(solver.items())))
    meas, _ = synth.generate(spec, truth=Parameters(TRUTH))
    return workflow.run(sur, [targets.from_measurement(meas)], verify="fom", mesh="coarse", max_refine=2,
                        solver=solver), TRUTH


@pytest.mark.slow
@pytest.mark.skipif(not SUR.exists(), reason="the reference surrogate is not committed yet")
def test_fom_verified_fit_and_recovered_parameters(recovered):
    res, truth = recovered
    q = res.verification.quality_fom["compression_relaxation"]
    assert q["r2_force"] >= 0.99 and q["r2_volume_zp"] >= 0.99, q
    # the parameters the data determine precisely (data part of the 95 % interval within
    # +-10 %) come back within 10 %; the weakly determined ones (here nu and beta, a
    # correlated pair) are checked against their own intervals in
    # test_truth_within_the_reported_uncertainty. The total interval also counts the FOM's
    # time-discretisation error (calibration.numerical), which the synthetic data share.
    precise = [e for e in res.estimates if e.status == "identifiable" and e.log_scale and 1.96 * e.sd_log_data <= 0.1]
    assert {"c0", "c_f", "c_fd"} <= {e.name for e in precise}
    for e in precise:
        err = abs(res.values[e.name] / truth[e.name] - 1.0)
        assert err < 0.1, (e.name, res.values[e.name], truth[e.name])
    assert all(e.sd_log_numerical > 0 for e in res.estimates)


@pytest.mark.slow
@pytest.mark.skipif(not SUR.exists(), reason="the reference surrogate is not committed yet")
def test_truth_within_the_reported_uncertainty(recovered):
    """The FOM measures its volumes like the data (pixelised images), so the systematic
    pixelisation error (about 0.4 pp) no longer pulls c0 and c_f (it did by 2-3 % when the
    exact FE volumes were compared with image volumes)."""
    res, truth = recovered
    for e in res.estimates:
        if e.status == "identifiable":
            d = np.log(res.values[e.name] / truth[e.name]) if e.log_scale else res.values[e.name] - truth[e.name]
            assert abs(d) <= 1.96 * e.sd_log, (e.name, res.values[e.name], truth[e.name], e.sd_log)
