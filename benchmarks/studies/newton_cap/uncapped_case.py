"""One drawn case of benchmarks/discrepancy_drawn.py with the workflow's Newton cap set
(``Settings.newton_maxiter``; "none": the FOM's 25), to separate the cap's effect on the
evidence from other changes since an earlier run.

    python benchmarks/studies/newton_cap/uncapped_case.py none control-1
"""
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
import discrepancy_drawn as dd  # noqa: E402


def main():
    from oomech.discrepancy import workflow
    cap = None if sys.argv[1] == "none" else int(sys.argv[1])
    case_id = sys.argv[2]
    plain = workflow.Settings
    workflow.Settings = lambda **kw: plain(**kw, newton_maxiter=cap)
    case = next(c for c in dd.draw() if c["id"] == case_id)
    r = dd.run_case(case)
    row = {"id": case_id, "newton_maxiter": cap, "answer": r["answer"], "reason": r["reason"],
           "fom_runs": r["fom_runs"], "seconds": round(r["seconds"], 1)}
    with open(HERE / "uncapped_case.jsonl", "a") as fh:
        fh.write(json.dumps(row) + "\n")
    print(json.dumps(row))


if __name__ == "__main__":
    main()
