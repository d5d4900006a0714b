"""``conform run``: the bundled suite (or any scenes) through every backend, compared pair by pair.

Exit status: 0 everything conforms (known deviations aside), 1 some pixel is
``mismatch``, 2 bad input, 3 a requested backend is unavailable (with what to
install), 4 a backend crashed or timed out on some scene.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Optional

import numpy as np
import typer

from renderer.options import PROFILES, RenderOptions

from .run import ALL_BACKENDS, BackendMissing, RunConfig, Runner, exit_status, run_suite
from .limits import DEFAULT_MEMORY_BUDGET
from .scene_loader import SceneError
from .tolerance import CODE, LEVELS, VERDICTS

EXIT_MISSING = 3

# dEQP's palette where it has one (missing magenta, unexpected red, partial yellow, correct grey)
PALETTE = {
    "identical": (64, 64, 64), "edge": (255, 255, 0), "clip": (255, 140, 200), "tie": (255, 200, 0), "line": (0, 200, 255),
    "point": (0, 120, 255), "color": (128, 128, 128), "depth": (0, 160, 0), "depth-order": (160, 255, 160),
    "mismatch": (255, 0, 0),
}


def parse_backends(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in ALL_BACKENDS]
    if bad or not names:
        raise typer.BadParameter(f"{', '.join(bad) or '(none)'}: choose from {', '.join(ALL_BACKENDS)}")
    return names


def verdict_image(codes: np.ndarray, missing: np.ndarray | None = None) -> np.ndarray:
    """(H, W) verdict codes -> (H, W, 3) uint8; mismatch pixels one side lacks are magenta."""
    lut = np.array([PALETTE[v] for v in VERDICTS], np.uint8)
    img = lut[codes]
    if missing is not None:
        img[(codes == CODE["mismatch"]) & missing] = (255, 0, 255)
    return img


def save_frames(out: Path, record: dict[str, Any], frames: dict[str, Any]) -> None:
    """OUT/scenes/<name>/: what the HTML report (conformance.report) needs, written as each scene ends.

    Per backend ``<backend>.png``, ``<backend>-depth.npy`` (float64) and ``<backend>-ids.npy`` (int32,
    the assembled primitive behind each pixel as compared, -1 none); per pair ``<pair>-verdicts.png``,
    ``<pair>-depth-verdicts.png`` and the per-pixel codes ``<pair>-color-codes.npy`` /
    ``<pair>-depth-codes.npy`` (uint8 indices into ``scene.json``'s ``verdicts``); and ``scene.json``,
    the manifest of what this run saved (so a stale file of an earlier run is never shown).
    """
    from PIL import Image

    from .cli import safe_name

    folder = out / "scenes" / safe_name(record["scene"])
    folder.mkdir(parents=True, exist_ok=True)
    ids: dict[str, np.ndarray] = {}
    shape = None
    for name, frame in frames.items():
        if name.startswith("_"):
            continue
        Image.fromarray(np.ascontiguousarray(frame.color), "RGBA").save(folder / f"{name}.png")
        np.save(folder / f"{name}-depth.npy", frame.depth)
        ids[name] = np.asarray(frame.source_ids() if name == "software" else frame.ids, np.int32)
        np.save(folder / f"{name}-ids.npy", ids[name])
        shape = list(frame.color.shape[:2])
    pairs = []
    for cmp in frames.get("_comparisons", []):
        a, b = cmp.pair.split("-", 1)
        missing = (ids[a] >= 0) != (ids[b] >= 0) if a in ids and b in ids else None
        Image.fromarray(verdict_image(cmp.color_verdicts, missing), "RGB").save(folder / f"{cmp.pair}-verdicts.png")
        Image.fromarray(verdict_image(cmp.depth_verdicts), "RGB").save(folder / f"{cmp.pair}-depth-verdicts.png")
        np.save(folder / f"{cmp.pair}-color-codes.npy", np.asarray(cmp.color_verdicts, np.uint8))
        np.save(folder / f"{cmp.pair}-depth-codes.npy", np.asarray(cmp.depth_verdicts, np.uint8))
        pairs.append(cmp.pair)
    manifest = {"scene": record["scene"], "path": record.get("path"), "shape": shape,
                "backends": list(ids), "pairs": pairs, "verdicts": list(VERDICTS)}
    tmp = folder / "scene.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1) + "\n")
    tmp.replace(folder / "scene.json")


def _line(rec: dict[str, Any]) -> str:
    parts = []
    for p in rec.get("pairs", []):
        c = p.get("color", {})
        bad = c.get("mismatch", 0) + p.get("depth", {}).get("mismatch", 0)
        tolerated = sum(v for k, v in c.items() if k not in ("identical", "mismatch")) + sum(
            v for k, v in p.get("depth", {}).items() if k not in ("identical", "mismatch"))
        parts.append(f"{p['pair']}: {p['verdict']}" + (f" ({bad} mismatch)" if bad else "")
                     + (f" [{tolerated} tolerated]" if tolerated and not bad else ""))
    return f"{rec['verdict']:<16} {rec['scene']:<36} " + "; ".join(parts)


def summary_table(records: list[dict[str, Any]]) -> Any:
    from rich.table import Table

    pairs = sorted({p["pair"] for r in records for p in r.get("pairs", [])})
    table = Table(title="conform run")
    table.add_column("verdict")
    for pair in pairs:
        table.add_column(pair, justify="right")
    table.add_column("scenes", justify="right")
    verdicts = sorted({r["verdict"] for r in records})
    for v in verdicts:
        row = [v]
        for pair in pairs:
            row.append(str(sum(1 for r in records for p in r.get("pairs", []) if p["pair"] == pair and p["verdict"] == v)))
        row.append(str(sum(1 for r in records if r["verdict"] == v)))
        table.add_row(*row)
    return table


def run(paths: list[Path], config: RunConfig, report: Path, json_out: Path | None, resume: bool,
        self_contained: bool = False, junit: Path | None = None, jobs: int = 1, dask: str | None = None) -> int:
    from rich.console import Console

    from .cli import scene_paths

    tty = sys.stdout.isatty()
    console = Console(stderr=False, width=None if tty else 160)
    files = scene_paths(paths)
    missing_files = [str(p) for p in files if not p.exists()]
    if missing_files:
        for m in missing_files:
            typer.echo(f"error: {m}: no such scene file or folder", err=True)
        return 2
    try:
        runner = Runner(config)
        runner.start()
    except BackendMissing as exc:
        typer.echo(f"error: {exc}", err=True)
        return EXIT_MISSING
    for name, why in runner.missing.items():
        typer.echo(f"warning: {name} unavailable, running without it (--allow-missing): {why}", err=True)
    results = report / "results.jsonl"
    n = len(files)
    count = {"i": 0}

    progress = None
    if tty:
        from rich.progress import Progress

        progress = Progress(console=console, transient=True)
        task = progress.add_task("scenes", total=n)
        progress.start()

    def on_result(rec: dict[str, Any], frames: dict[str, Any] | None) -> None:
        count["i"] += 1
        for problem in rec.get("error", []) if rec.get("refused") or (frames is None and rec["verdict"] == "bad-input") else []:
            typer.echo(f"error: {problem}", err=True)
        if frames is not None:  # a pool's workers save their own
            save_frames(report, rec, frames)
        console.print(f"[{count['i']:>3}/{n}] {_line(rec)}", highlight=False, markup=False, soft_wrap=True)
        if progress is not None:
            progress.update(task, advance=1, description=rec["scene"])

    def on_error(path: Path, exc: SceneError) -> None:
        for p in exc.problems:
            typer.echo(f"error: {p}", err=True)

    pool = None
    if dask:
        from .pool import DaskPool

        pool = DaskPool(dask, config, report)
        runner.jobs = f"dask {dask}"
    elif jobs != 1:
        from .pool import LocalPool, default_jobs

        pool = LocalPool(jobs, config, report)
        runner.jobs = f"{default_jobs(jobs)} local workers"
    try:
        with runner:
            if pool is not None:
                runner.close()  # its GL workers checked availability; each pool worker makes its own
            records = run_suite(files, runner, results, resume=resume, on_result=on_result, on_error=on_error,
                                pool=pool)
            meta = runner.metadata()
    except KeyboardInterrupt:
        typer.echo(f"interrupted: finished scenes are in {results}; continue with --resume", err=True)
        return 130
    finally:
        if progress is not None:
            progress.stop()
        if pool is not None:
            pool.close()
    document = {"meta": meta, "scenes": records}
    if json_out:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        tmp = json_out.with_suffix(json_out.suffix + ".tmp")
        tmp.write_text(json.dumps(document, indent=1) + "\n")
        tmp.replace(json_out)
    console.print(summary_table(records))
    from .report import write_junit, write_report

    page = write_report(meta, records, report, self_contained=self_contained)  # and REPORT/results.json
    if junit:
        write_junit(records, meta, junit)
    known = sorted({p["known_deviation"] for r in records for p in r.get("pairs", []) if "known_deviation" in p})
    if known:
        console.print(f"known deviations (KNOWN_DEVIATIONS.md, not counted as failures): {', '.join(known)}")
    status = exit_status(records)
    console.print(f"results: {results}" + (f", {json_out}" if json_out else "") + (f", {junit}" if junit else "")
                  + f"; report: {page}; exit status {status}")
    return status


def run_cmd(
    paths: list[Path] = typer.Argument(None, help="scene files or folders (default: the bundled scenes/)"),
    backends: str = typer.Option(",".join(ALL_BACKENDS), help="comma-separated: software, moderngl, osmesa"),
    tolerance: str = typer.Option("implementation", help=f"one of: {', '.join(LEVELS)}"),
    profile: str = typer.Option("mesa", help=f"software renderer profile, one of: {', '.join(PROFILES)}"),
    precision: Optional[str] = typer.Option(None, help="software precision: float32, float64, exact, adaptive"),
    subpixel_bits: Optional[int] = typer.Option(None, help="software sub-pixel bits (0 = no snapping)"),
    tie_rule: Optional[str] = typer.Option(None, help="software tie rule"),
    snap_rounding: Optional[str] = typer.Option(None, help="software snap rounding"),
    line_algorithm: Optional[str] = typer.Option(None, help="software line algorithm"),
    line_interpolation: Optional[str] = typer.Option(None, help="software line t: projection (spec) or major-axis"),
    point_rule: Optional[str] = typer.Option(None, help="software point rule: core or legacy"),
    report: Path = typer.Option(Path("reports/latest"), help="folder for the HTML report, results and images"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="write the whole JSON document here"),
    jobs: int = typer.Option(1, "--jobs", "-j", help="worker processes (0 = one per core)"),
    dask: Optional[str] = typer.Option(None, help="run on a Dask cluster: the scheduler's address (tcp://host:8786)"),
    resume: bool = typer.Option(False, help="skip scenes already in REPORT/results.jsonl"),
    timeout: float = typer.Option(60.0, help="seconds per scene per GL backend"),
    gl_device: Optional[int] = typer.Option(None, help="EGL device index for moderngl (default: llvmpipe)"),
    allow_missing: bool = typer.Option(False, help="run without unavailable GL backends instead of exit 3"),
    memory_budget: int = typer.Option(DEFAULT_MEMORY_BUDGET, help="refuse scenes estimated above this (bytes)"),
    insist: bool = typer.Option(False, help="run even when exact arithmetic is estimated to take hours"),
    self_contained: bool = typer.Option(False, help="write the HTML report as one file, images embedded"),
    junit: Optional[Path] = typer.Option(None, help="also write JUnit XML here (a test case per scene and pair)"),
) -> None:
    """Run scenes through the software renderer and real OpenGL; classify every pixel of every pair."""
    from .cli import _fail, _options

    if tolerance not in LEVELS:
        _fail([f"--tolerance {tolerance}: choose from {', '.join(LEVELS)}"])
    opts: RenderOptions = _options(profile, precision=precision, subpixel_bits=subpixel_bits, tie_rule=tie_rule,
                                   snap_rounding=snap_rounding, line_algorithm=line_algorithm,
                                   line_interpolation=line_interpolation, point_rule=point_rule)
    if opts.convention != "gl":
        _fail(["conform run compares with GL: the software convention must be gl"])
    config = RunConfig(backends=parse_backends(backends), level=tolerance, options=opts, profile=profile,
                       timeout=timeout, gl_device=gl_device, allow_missing=allow_missing,
                       memory_budget=memory_budget, insist=insist)
    if jobs < 0:
        _fail([f"--jobs {jobs}: give 0 (one per core) or a positive number"])
    raise typer.Exit(run(paths or [], config, report, json_out, resume, self_contained, junit, jobs, dask))
