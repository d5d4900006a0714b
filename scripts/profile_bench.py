"""cProfile of one benchmark scene in one precision (mesa profile), top 15 by cumulative time
(or by ``--sort tottime``: where the time is spent, not who calls).

    python scripts/profile_bench.py lines float64 [OUT.txt] [--sort tottime]

One render first (imports, caches), then one render under cProfile. Used for the profiles of
docs/performance-profiles-15.md.
"""

from __future__ import annotations

import cProfile
import io
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from conformance.bench_scenes import bench_scene  # noqa: E402
from renderer import make_options, render  # noqa: E402


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--sort")]
    sort = "cumulative"
    if "--sort" in sys.argv:
        sort = sys.argv[sys.argv.index("--sort") + 1]
        args.remove(sort)
    name, prec = args[0], args[1]
    scene, opts = bench_scene(name), make_options("mesa", precision=prec)
    render(scene, opts)
    prof = cProfile.Profile()
    prof.enable()
    render(scene, opts)
    prof.disable()
    text = io.StringIO()
    stats = pstats.Stats(prof, stream=text)
    stats.strip_dirs() if sort == "tottime" else None
    stats.sort_stats(sort).print_stats(15)
    if len(args) > 2:
        Path(args[2]).write_text(text.getvalue())
    else:
        print(text.getvalue())


if __name__ == "__main__":
    main()
