import importlib
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_folders_are_subpackages_of_oomech():
    for name in ("fom", "rom", "surrogate", "datasets", "reports"):
        mod = importlib.import_module(f"oomech.{name}")
        assert Path(mod.__file__).resolve().parent == ROOT / name


def test_no_top_level_import_names_taken(tmp_path):
    # run outside the source tree: the installed project must not provide these names
    code = ("import importlib.util, sys\n"
            "for n in ('datasets', 'surrogate', 'reports', 'fom', 'rom'):\n"
            "    s = importlib.util.find_spec(n)\n"
            f"    assert s is None or not str(s.origin or '').startswith({str(ROOT)!r}), n\n"
            "import oomech.datasets, oomech.surrogate, oomech.reports\n")
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True)
