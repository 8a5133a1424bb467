"""One provenance record (commit, machine, date, command) for every benchmark JSON."""
import ast
import json
import subprocess
from pathlib import Path

from oomech import provenance

ROOT = Path(__file__).resolve().parents[1]


def test_stamp_names_the_checkout_commit_and_the_command():
    s = provenance.stamp(["benchmarks/fom_speed.py", "--out", "x y.json"])
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    if head.returncode == 0:
        assert s["commit"] == head.stdout.strip() and isinstance(s["dirty"], bool)
    assert s["command"] == "python benchmarks/fom_speed.py --out 'x y.json'"
    assert s["cpus"] >= 1 and s["date"].endswith("+00:00") and s["machine"]


def test_write_adds_the_record_beside_the_results(tmp_path):
    path = provenance.write({"ratio": 2.5, "provenance": "stale"}, tmp_path / "b.json", argv=["oomech", "verify"])
    back = json.loads(path.read_text())
    assert back["ratio"] == 2.5 and back["provenance"]["command"] == "oomech verify"


def test_every_benchmark_writes_its_json_through_the_helper():
    scripts = [*ROOT.glob("benchmarks/*.py"), *ROOT.glob("benchmarks/studies/*/*.py")]
    bad = []
    for p in scripts:
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                if name == "write_json" or (name == "dump" and getattr(f.value, "id", "") == "json"):
                    bad.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert scripts and not bad, bad
