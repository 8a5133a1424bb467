"""File writing without half-written results: write to a temporary name, then rename."""
from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from oomech.errors import InputError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success,
    with the permissions a plain ``open(path, "w")`` would give (``mkstemp`` makes the
    temporary file readable by its owner only)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix + ".tmp",
                               dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    """The process umask, read without changing it where the OS allows (setting it, even
    for a moment, would race with files other threads create)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_output(path, field: str) -> Path:
    """Refuse, before any work, an output path that cannot be written: one under an
    existing file, or whose nearest existing folder does not take a new file (read-only,
    no permission). Probes with a temporary file it removes; creates nothing else.
    Raises InputError naming ``field``."""
    path = Path(path)
    anc = path if path.is_dir() else path.parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise InputError(field, f"{path} is under {anc}, which is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".oomech-probe.", dir=anc)
    except OSError as exc:
        raise InputError(field, f"{path}: cannot write in {anc} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
    return path


def write_json(obj, path) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")
    return Path(path)


def write_text(text: str, path) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_netcdf(ds, path, encoding=None) -> Path:
    """Write an xarray Dataset to netCDF4 atomically; every data variable must carry units."""
    missing = [n for n, v in ds.variables.items() if "units" not in v.attrs]
    if missing:
        raise ValueError(f"variables without a 'units' attribute: {missing}")
    with atomic_path(path, suffix=".nc.tmp") as tmp, _local_scheduler():
        ds.load().to_netcdf(tmp, format="NETCDF4", engine="netcdf4", encoding=encoding)
    return Path(path)


def _local_scheduler():
    """The write's own scheduler: the data are loaded into memory first and written by
    the calling thread, whatever dask scheduler the process holds (a distributed Client
    set as default, or a config naming one whose client is gone, would otherwise be asked
    for a lock). Without dask there is nothing to pin."""
    try:
        import dask
    except ImportError:
        return contextlib.nullcontext()
    return dask.config.set(scheduler="synchronous")


def save_figure(fig, path, **kw) -> Path:
    with atomic_path(path, suffix=Path(path).suffix) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".") or "png", **kw)
    return Path(path)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


#: the child process of :func:`probe_netcdf` gets this many seconds, plus one for every
#: ``PROBE_BYTES_PER_S`` bytes of the file, before the file is refused: the HDF5 library can
#: loop forever on a damaged file (one flipped bit in a B-tree node is enough), while an intact
#: 7.7 MB campaign is read in 0.6 s, the interpreter's start included
PROBE_TIMEOUT_S = 30.0
PROBE_BYTES_PER_S = 10e6

#: reads every variable of a netCDF file in a child process (see :func:`probe_netcdf`)
_PROBE = ("import sys\n"
          "try:\n"                   # a CPU budget: a child left behind by a killed parent ends too
          "    import resource\n"
          "    resource.setrlimit(resource.RLIMIT_CPU, (int(sys.argv[2]), int(sys.argv[2]) + 1))\n"
          "except (ImportError, ValueError, OSError):\n"
          "    pass\n"
          "import netCDF4\n"
          "with netCDF4.Dataset(sys.argv[1]) as d:\n"
          "    for g in [d, *d.groups.values()]:\n"
          "        for v in g.variables.values():\n"
          "            v[...]\n")


def probe_netcdf(path, field: str) -> None:
    """Read ``path`` once in a child process before this one opens it: the HDF5 library can
    crash the process on a damaged file (flipped bits in its metadata), which no exception
    handler catches, or loop in it forever. A child killed by a signal or still reading after
    the time limit means a damaged file: InputError naming ``field``; any other outcome leaves
    the reading (and its error message) to the caller."""
    limit = PROBE_TIMEOUT_S + Path(path).stat().st_size / PROBE_BYTES_PER_S
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE, str(path), str(int(np.ceil(limit)) + 1)],
                           capture_output=True, timeout=limit)
    except subprocess.TimeoutExpired:
        raise InputError(field, f"{path} is damaged: the netCDF library was still reading it after "
                                f"{limit:.0f} s (it loops on damaged metadata)") from None
    if r.returncode < 0:
        raise InputError(field, f"{path} is damaged: the netCDF library crashed reading it (signal {-r.returncode})")
