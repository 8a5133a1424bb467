"""The HTML report: self-contained, every figure renders in headless Chromium."""
import re
import shutil
import subprocess

import numpy as np
import pytest

from oomech.reports import html


def _png(path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot(np.arange(5))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def fake_run(tmp_path):
    for stage, name in (("screen", "screening"), ("calibrate", "fit"), ("validate", "validation"), ("fields", "J")):
        _png(tmp_path / stage / f"{name}.png")
    state = {"dataset": {"campaign": "c.nc", "sha": "x", "usable_samples": 10},
             "surrogate": {"test": {"force_nrmse": 0.01, "per_protocol": {"a": {"force_nrmse_mean": 0.01}}}},
             "calibrate": {"table": {"rows": [{"protocol": "compression_relaxation", "fom.r2_force": 0.995}],
                                     "estimates": [{"name": "c0", "value": 1.0, "sd_log": 0.1, "interval95": [0.9, 1.1],
                                                    "status": "identifiable"}], "seconds": {"search": 1.0, "uncertainty": 1.0},
                                     "correlated_pairs": [{"a": "nu", "b": "beta", "r": -0.99}]}},
             "speed": {"fom_seconds_relaxation": 8.0, "surrogate_seconds_4_protocols": 1e-4, "speedup": 8e4, "mesh": "coarse"},
             "rom": {"status": "not available"}, "discrepancy": {"status": "not available"}}
    return html.write_report(tmp_path, state, "quick")


def test_report_is_self_contained_and_its_metrics_are_written(tmp_path):
    path = fake_run(tmp_path)
    text = path.read_text()
    assert text.count("data:image/png;base64,") == 4
    assert not re.search(r'src="(?!data:)', text)          # nothing loaded from outside
    import json
    m = json.loads((tmp_path / "report.json").read_text())
    assert m["calibration.fom_r2_force"] == 0.995 and m["surrogate.speedup"] == 8e4
    assert "nu-beta -0.99" in text          # the correlated pair, named as in the Markdown report


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed (.ci/run installs it)")
def test_report_renders_in_headless_chromium_with_every_figure(tmp_path):
    path = fake_run(tmp_path)
    out = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000",
                          "--dump-dom", path.resolve().as_uri()], capture_output=True, text=True, timeout=120)
    dom = out.stdout
    total = re.search(r'data-images-total="(\d+)"', dom)
    loaded = re.search(r'data-images-loaded="(\d+)"', dom)
    assert total and loaded, out.stderr[-2000:]
    assert int(total.group(1)) == 4 and int(loaded.group(1)) == 4


def test_estimates_sit_beside_the_truth_with_units_and_four_digits():
    rows = html.estimate_rows([{"name": "c0", "value": 21534.7, "interval95": [19330.2, 24860.0], "status": "identifiable"},
                               {"name": "k_ref", "value": 1.3e-12, "interval95": [4.6e-13, 1.3e-12],
                                "status": "bounded on one side"}], {"c0": 2.2e4, "k_ref": 1.4e-12})
    assert rows[0] == {"parameter": "c0", "unit": "Pa", "estimate": "21530", "truth": "22000",
                       "95 % interval": "[19330, 24860]", "covers truth": "yes", "status": "identifiable"}
    assert rows[1]["unit"] == "m4 N-1 s-1" and rows[1]["estimate"] == "1.3e-12" and rows[1]["covers truth"] == "no"


def test_failed_verification_rows_are_highlighted():
    page = html._table([{"check": "a", "passed": True}, {"check": "b", "passed": False}],
                       fail=lambda r: r["passed"] is False)
    assert page.count("<tr class='fail'>") == 1 and page.index("<tr class='fail'>") > page.index(">a<")


def test_the_discrepancy_report_states_what_the_data_can_detect():
    """reports.discrepancy.markdown: the table of the smallest strengths the data would flag,
    one row per candidate and shape node, "not detectable" where a signature lies in the
    baseline's span, with the naming's level in the sentence above it."""
    from oomech.reports import discrepancy as report
    f = {"answer": "none needed", "reason": "r", "added": {},
         "scores": [{"name": "baseline", "strength": 0.0, "ic": 1.0}],
         "evidence": {"alpha": 0.01, "level_per_candidate": 0.01 / 6, "n_eff": 100.0, "n": 200, "candidates": []},
         "localisation": {"rows": []}, "gap": [],
         "detection": [{"name": "ooplasm viscoelasticity", "shape_parameter": "op_visc_time", "shape": 7.07,
                        "strength": 0.04}, {"name": "anisotropic permeability", "shape_parameter": None,
                                            "shape": None, "strength": None}]}
    md = report.markdown(f)
    assert "What these data can detect" in md and "0.0017" in md
    assert "| ooplasm viscoelasticity | op_visc_time = 7.07 | 0.04 |" in md
    assert "| anisotropic permeability | - | not detectable |" in md
