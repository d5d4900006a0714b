"""The sweep summary (conformance/sweeps/summary.py) folds a sweep's JSON lines in one streaming pass:
what it keeps is bounded whatever the number of points (chart bins, table rows, problem entries), the
last line of a point wins, points come back in sweep order whatever order they finished in, and the
JSON document is streamed from the file. The records are real ones (one far-near point rendered through
Mesa), copied to thousands of parameter values with varied counts."""

from __future__ import annotations

import copy
import json
import random

import numpy as np
import pytest

from conformance.run import RunConfig, Runner
from conformance.sweeps import SWEEPS, run_point, summarize, summarize_file
from conformance.sweeps.charts import chart, write_html
from conformance.sweeps.summary import CHART_BINS, KEEP, TABLE_ALL, TABLE_BINS, write_document

SWEEP = SWEEPS["far-near"]


@pytest.fixture(scope="module")
def template():
    with Runner(RunConfig(backends=("software", "moderngl"))) as runner:
        return run_point(SWEEP, 1e4, runner, precisions=("float32", "exact"))


def _point(template, i, value, mismatch=0):
    rec = copy.deepcopy(template)
    rec.update(value=value, key=repr(value), label=f"p{i}")
    pair = rec["modes"]["float32"]["pairs"]["software-moderngl"]
    pair["color"] = {**pair["color"], "depth-order": i % 7}
    if mismatch:
        pair["verdict"], rec["status"] = "mismatch", "mismatch"
        pair["color"]["mismatch"] = mismatch
    return rec


def _write(path, template, n, seed=0):
    """n points at values 10 + i, written in a shuffled order, with a superseded line for point 0 and a
    cut-short line at the end (an interrupted run). Point 3 * n // 4 mismatches on 5 pixels."""
    values = [10.0 + i for i in range(n)]
    order = list(range(n))
    random.Random(seed).shuffle(order)
    lines = [json.dumps({"meta": {"sweep": SWEEP.name}})]
    stale = _point(template, 0, values[0], mismatch=99)
    lines.append(json.dumps(stale))
    for i in order:
        lines.append(json.dumps(_point(template, i, values[i], mismatch=5 if i == 3 * n // 4 else 0)))
    path.write_text("\n".join(lines) + "\n" + lines[-1][:50])
    return values


def test_template_is_a_real_record(template):
    assert template["status"] == "ok" and set(template["modes"]) == {"float32", "exact"}
    assert "software-moderngl" in template["modes"]["float32"]["pairs"]


def test_large_sweep_is_folded_in_order_and_bounded(template, tmp_path):
    n = 5 * CHART_BINS
    path = tmp_path / f"sweep-{SWEEP.name}.jsonl"
    values = _write(path, template, n)
    s = summarize_file(SWEEP, path)
    assert s.count == n and s.statuses == {"ok": n - 1, "mismatch": 1}  # the stale line for point 0 lost
    assert s.binned and s.bins == CHART_BINS and s.bin_value == values[::5]  # sweep order, not file order
    series = s.series[("pair", "float32", "software-moderngl", "color", "depth-order")]
    assert len(series) == CHART_BINS and np.array_equal(series, [max(j % 7 for j in range(5 * b, 5 * b + 5))
                                                                 for b in range(CHART_BINS)])
    assert len(s.rows) <= TABLE_BINS + KEEP and [r["value"] for r in s.rows][:3] == [values[0], values[n // 100],
                                                                                        values[2 * n // 100]]
    assert any(r["status"] == "mismatch" for r in s.rows)  # a point that is not ok is always in the table
    d = s.result()
    mism = [p for p in d["problems"] if p["status"] == "mismatch"]
    assert [p["value"] for p in mism] == [values[3 * n // 4]] and d["problem_counts"] == {"mismatch": 1}
    png = chart(s, tmp_path / "c.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_problems_and_rows_are_capped_but_counted(template, tmp_path):
    recs = [_point(template, i, 10.0 + i, mismatch=1) for i in range(TABLE_ALL + 3 * KEEP)]
    s = summarize_file(SWEEP, _jsonl(tmp_path, recs))
    d = s.result()
    assert d["problems_total"] == len(recs) and len(d["problems"]) == KEEP
    assert len(s.rows) <= TABLE_BINS + KEEP
    page = write_html(tmp_path).read_text()
    assert f"{len(recs)} entries" in page and f"{len(s.rows)} of {len(recs)} points" in page


def test_small_sweep_keeps_every_point_and_matches_the_list_summary(template, tmp_path):
    recs = [_point(template, i, 10.0 + i, mismatch=i == 2) for i in range(12)]
    s = summarize_file(SWEEP, _jsonl(tmp_path, recs[::-1]))
    assert not s.binned and [r["value"] for r in s.rows] == [r["value"] for r in recs]
    assert s.result() == summarize(SWEEP, recs)


def test_json_document_streams_every_point_in_sweep_order(template, tmp_path):
    n = 1500
    values = _write(tmp_path / f"sweep-{SWEEP.name}.jsonl", template, n, seed=3)
    s = summarize_file(SWEEP, tmp_path / f"sweep-{SWEEP.name}.jsonl")
    write_document(tmp_path / "doc.json", {"run": 1}, {SWEEP.name: s}, tmp_path)
    doc = json.loads((tmp_path / "doc.json").read_text())
    assert doc["meta"] == {"run": 1}
    got = doc["sweeps"][SWEEP.name]
    assert [p["value"] for p in got["points"]] == values and got["summary"]["points"] == n
    assert got["points"][0]["status"] == "ok"  # the last line of point 0, not its stale one
    assert not (tmp_path / "doc.json.tmp").exists()


def _jsonl(folder, recs):
    path = folder / f"sweep-{SWEEP.name}.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    return path
