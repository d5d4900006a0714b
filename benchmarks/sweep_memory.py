"""Peak memory of `conform sweep` against the number of points (a measurement, not a test).

    .venv/bin/python benchmarks/sweep_memory.py [--points 1000 10000] [--jobs 2] [--sweep far-near]

Runs `conform sweep SWEEP --points N --precisions float64 -j J --json ...` once per N, in a fresh
report folder, and prints the wall time, the controlling process's peak resident memory (VmHWM in
/proc, polled every 50 ms: the controller is where records, charts and the JSON document are made;
the pool's workers hold one point at a time), the size of the JSON lines and of the JSON document.
The claim it checks: the controller's peak does not grow with N (conformance/sweeps/summary.py).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _hwm_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def measure(sweep: str, points: int, jobs: int, folder: Path) -> dict[str, float]:
    cmd = [sys.executable, "-m", "conformance.cli", "sweep", sweep, "--points", str(points), "--precisions",
           "float64", "-j", str(jobs), "--report", str(folder), "--json", str(folder / "sweep.json")]
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = 0
    while proc.poll() is None:
        peak = max(peak, _hwm_kib(proc.pid) or 0)
        time.sleep(0.05)
    wall = time.perf_counter() - t
    if proc.returncode not in (0, 1):
        raise SystemExit(f"conform sweep exited {proc.returncode}: {proc.stderr.read().decode()[-2000:]}")
    return {"wall_s": wall, "peak_mib": peak / 1024, "status": proc.returncode,
            "jsonl_mib": (folder / f"sweep-{sweep}.jsonl").stat().st_size / 2**20,
            "json_mib": (folder / "sweep.json").stat().st_size / 2**20}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="*", default=[1000, 10000])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--sweep", default="far-near")
    args = ap.parse_args()
    print(f"conform sweep {args.sweep} --precisions float64 -j {args.jobs} --json ...")
    for n in args.points:
        with tempfile.TemporaryDirectory(prefix="sweep-memory-") as d:
            m = measure(args.sweep, n, args.jobs, Path(d))
        print(f"  {n:>7} points  {m['wall_s']:7.1f} s  controller peak {m['peak_mib']:6.1f} MiB  "
              f"jsonl {m['jsonl_mib']:6.1f} MiB  json {m['json_mib']:6.1f} MiB  exit {m['status']}", flush=True)


if __name__ == "__main__":
    main()
