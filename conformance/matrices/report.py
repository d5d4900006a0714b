"""The matrices report: a JSON document and an HTML page (``DIR/matrices.html``), no network resources.

:func:`document` turns the check results and the derivations into plain data
(also what ``--json`` writes). :func:`html_page` renders it from the run report's
template and stylesheet (``conformance/templates/matrices.html``, through
:func:`conformance.report.templating.render_page`), numbers for people (``1e6``,
not ``1000000.0``). Formulas are sympy's Unicode pretty text inside ``<pre>``
(readable without MathJax); the LaTeX of every expression is in the JSON.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path
from typing import Any, Sequence

import sympy as sp

from ..report.artifacts import write_atomic
from ..report.templating import human, render_page
from . import derivations as dv
from .checks import CheckResult
from .printed import FINDINGS, PRINTED, as_dict
from .symbolic import matrix_text, tidy

VERDICT_ORDER = ("disagrees", "expected-finding", "agrees", "info", "skipped")
CHECK_TITLES = {
    "0-derivations": "0. Derivations agree with each other",
    "1-builders": "1. The renderer's builders, exactly (random rational parameters)",
    "2-printed": "2. The matrices as printed in the seeds",
    "3-conventions": "3. Conventions: row vs column vectors, depth [0, 1] vs [-1, 1]",
    "4-mesa": "4. Against Mesa (glFrustum / glOrtho read back from OSMesa)",
    "5-conditioning": "5. Conditioning at extreme parameters",
    "user": "Your matrices (--check)",
}


def _expr(label: str, e: Any) -> dict[str, str]:
    shown = tidy(e)
    try:
        latex = sp.latex(shown, order="none")
    except Exception:  # some objects (tuples of relations) have no LaTeX form
        latex = ""
    try:
        text = sp.pretty(shown, use_unicode=True, wrap_line=False, order="none")
    except Exception:
        text = matrix_text(e)
    return {"label": label, "text": text, "latex": latex, "plain": sp.sstr(e)}


def derivation_doc(d: dv.Derivation) -> dict[str, Any]:
    return {
        "name": d.name, "title": d.title, "source": d.source, "convention": d.convention,
        "params": [str(p) for p in d.params], "assumptions": [sp.sstr(a) for a in d.assumptions],
        "conditions": [pm.as_text() + f"   [{pm.label}]" for pm in d.conditions],
        "forall": [str(s) for s in d.forall],
        "steps": [{"title": s.title, "text": s.text, "exprs": [_expr(lab, e) for lab, e in s.exprs]}
                  for s in d.steps],
        "result": _expr(d.name, d.result),
        "proofs": [{"name": p.name, "statement": p.statement, "holds": p.holds, "detail": p.detail,
                    "finding": p.finding} for p in d.proofs],
        "notes": list(d.notes),
    }


def document(results: Sequence[CheckResult], mesa_rows: Sequence[dict[str, Any]] = (),
             conditioning_rows: Sequence[dict[str, Any]] = (), meta: dict[str, Any] | None = None,
             include_derivations: bool = True) -> dict[str, Any]:
    counts = Counter(r.verdict for r in results)
    return {
        "meta": {"tool": "conform matrices", "date": time.strftime("%Y-%m-%d %H:%M:%S"),
                 "sympy": sp.__version__, **(meta or {})},
        "summary": {"ok": all(r.ok for r in results), "verdicts": dict(counts), "checks": len(results)},
        "checks": [r.as_dict() for r in results],
        "derivations": [derivation_doc(d) for d in dv.all_derivations()] if include_derivations else [],
        "printed": [as_dict(p) for p in PRINTED] if include_derivations else [],
        "findings": [{"key": f.key, "file": f.file, "section": f.section, "summary": f.summary,
                      "entries": {f"{i},{j}": v for (i, j), v in f.entries.items()}} for f in FINDINGS],
        "mesa": list(mesa_rows),
        "conditioning": [{k: v for k, v in r.items() if k != "entries"} for r in conditioning_rows],
    }


def write_json(doc: dict[str, Any], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2, default=str) + "\n")


# --- HTML ------------------------------------------------------------------------------------

def _cx(cx: dict[str, Any]) -> dict[str, Any]:
    """A counterexample as the page shows it: its sentence, the entry that differs, or its fields as text."""
    entry = ""
    if cx.get("entry"):
        entry = (f"entry {_entry(cx['entry'])}: expected {cx.get('expected_entry')}, got {cx.get('got_entry')}")
    fields = [] if cx.get("sentence") or entry else [(k, _text(v)) for k, v in cx.items()]
    return {"sentence": cx.get("sentence") or "", "entry": entry, "fields": fields}


def _entry(at: Any) -> str:
    return "(" + ", ".join(str(i) for i in at) + ")" if isinstance(at, (list, tuple)) else str(at)


def _text(v: Any) -> str:
    """A value of a counterexample as text: lists as (a, b), mappings as k = v, numbers for people."""
    if isinstance(v, dict):
        return ", ".join(f"{k} = {_text(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(_text(x) for x in v) + ")"
    return human(v) if isinstance(v, (int, float)) else str(v)


def _row(r: dict[str, Any]) -> dict[str, Any]:
    """A check result with what its table row shows, nothing as a Python or JSON repr."""
    det = r.get("details") or {}
    printed, derived = det.get("printed_entries") or {}, det.get("derived_entries") or {}
    entries = [{"at": _entry(at), "printed": printed.get(",".join(map(str, at)), "–"),
                "derived": derived.get(",".join(map(str, at)), "–")} for at in det.get("differing_entries") or []]
    return {"verdict": r["verdict"], "subject": r["subject"], "summary": r["summary"],
            "readings": det.get("readings") or [], "entries": entries,
            "cx": _cx(r["counterexample"]) if r.get("counterexample") else None}


def _view(doc: dict[str, Any]) -> dict[str, Any]:
    checks = doc["checks"]
    groups: dict[str, list] = {}
    for r in checks:
        groups.setdefault(r["check"], []).append(_row(r))
    counts = sorted(doc["summary"]["verdicts"].items(), key=lambda kv: VERDICT_ORDER.index(kv[0])
                    if kv[0] in VERDICT_ORDER else 99)
    findings = [_row(r) for r in checks if r["verdict"] == "expected-finding"]
    return {"groups": sorted(groups.items()), "counts": counts, "findings": findings,
            "mesa_table": [_mesa_row(m) for m in doc.get("mesa", [])],
            "cond_table": [_cond_row(c) for c in doc.get("conditioning", [])]}


def _args(values: Sequence[Any]) -> str:
    return ", ".join(human(float(v)) for v in values)


def _mesa_row(m: dict[str, Any]) -> dict[str, Any]:
    """A row of the ulp table; ``note``: why there is no ulp count against the exact matrix (a refusal)."""
    vs_exact = m.get("max_ulp_vs_exact")
    return {"case": m["case"], "args": _args(m["params"]), "readback": human(m.get("max_ulp_readback_vs_model")),
            "note": m.get("note", "") if "max_ulp_vs_exact" not in m else "",
            "vs_exact": human(vs_exact) if vs_exact is not None else "non-finite",
            "vs_inputs": human(m.get("max_ulp_vs_inputs32")), "rel": human(m.get("max_rel_error_vs_exact"), 3)}


def _cond_row(c: dict[str, Any]) -> list[str]:
    return [c["name"], _args(c["args"])] + [human(c[k], 3) for k in (
        "float32_worst_rel_error", "float64_worst_rel_error", "float32_worst_kappa", "float32_corner_error",
        "float64_corner_error")]


def html_page(doc: dict[str, Any]) -> str:
    """DIR/matrices.html: the checks, the findings and the derivations, in the run report's template and
    style (``conformance/templates/matrices.html``)."""
    return render_page("matrices.html", doc=doc, titles=CHECK_TITLES, **_view(doc))


def write_html(doc: dict[str, Any], folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "matrices.html"
    write_atomic(path, html_page(doc))
    return path
