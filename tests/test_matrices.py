"""`conform matrices`: derivations, the five checks, the seeds' misprints, user --check files, the CLI.

Wrong matrices (a sign flipped, transposed, near and far swapped) must be caught with a counterexample
that is itself correct: recomputed here with Fractions, the point lands where the report says under the
wrong matrix, and where the derivation says under the right one.
"""

from __future__ import annotations

import dataclasses
import json
import random
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from typer.testing import CliRunner

from conformance.cli import app
from conformance.matrices import checks as ck
from conformance.matrices import conditioning as cond
from conformance.matrices import derivations as dv
from conformance.matrices import mesa
from conformance.matrices import printed as pr
from conformance.matrices.floats import F32, round_f32, ulp_distance
from conformance.matrices.symbolic import COLUMN, apply
from conformance.matrices.user_check import CheckFileError, load, run_check
from renderer import transforms as tf
from renderer.numbers import get_precision
from tests.paths import ROOT

EXACT = get_precision("exact")
EXAMPLES = ROOT / "examples" / "matrices"
runner = CliRunner()


def q(s: str) -> Fraction:
    return Fraction(s)


def project(m, point, convention=COLUMN):
    """Apply a numeric matrix to a point exactly and divide by w."""
    img = apply(m, [Fraction(v) if not isinstance(v, Fraction) else v for v in point], convention)
    return [img[i] / img[3] for i in range(3)]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """One full `conform matrices --json --report` run, shared by the tests that read its output."""
    out = tmp_path_factory.mktemp("matrices")
    res = runner.invoke(app, ["matrices", "--json", str(out / "m.json"), "--report", str(out / "rep"), "-v"])
    return res, json.loads((out / "m.json").read_text()), (out / "rep" / "matrices.html").read_text()


# --- derivations -----------------------------------------------------------------------------------

def test_pseudodepth_solution_meets_the_slides_boundary_conditions():
    d = dv.pseudodepth()
    a, b = d.result
    zstar = lambda z: (a * z + b) / (-z)  # noqa: E731
    assert sp.simplify(zstar(-dv.N)) == -1 and sp.simplify(zstar(-dv.F)) == 1


@pytest.mark.parametrize("name", ["frustum", "ortho", "perspective"])
def test_projection_derivations_send_near_to_minus_one_and_far_to_plus_one(name):
    d = dv.get(name)
    for z, target in ((-dv.near, -1), (-dv.far, 1)):
        img = d.result * sp.Matrix([dv.x, dv.y, z, 1])
        assert sp.simplify(img[2] / img[3] - target) == 0


def test_every_proof_holds_or_is_a_registered_seed_finding():
    for r in ck.check_derivations_cached():
        assert r.verdict in (ck.AGREES, ck.EXPECTED), (r.subject, r.summary)
    assert [r.subject for r in ck.check_derivations_cached() if r.verdict == ck.EXPECTED] == [
        "t_persp_five_point: five-point-determinate"]


def test_five_point_construction_leaves_a_family_and_its_counterexample_is_real():
    d = dv.t_persp_five_point()
    proof = next(p for p in d.proofs if p.name == "five-point-determinate")
    assert not proof.holds and proof.finding == "003-5.63-underdetermined"
    member = sp.Matrix([[sp.Rational(e) for e in row] for row in proof.counterexample["member"]])
    assert member.det() != 0
    ex = {dv.V_x: 0, dv.V_y: 0, dv.V_sx: 2, dv.V_sy: 2, dv.fp: sp.Rational(1, 2), dv.bp: 1}
    five = [pm for pm in d.conditions if pm.label.startswith("5.6")]
    assert len(five) == 5
    for pm in five:   # all five maps of 5.62-5.63 hold for the member (up to a factor) ...
        img = sp.Matrix([list(pm.point)]).subs(ex) * member
        tgt = sp.Matrix([list(pm.image)]).subs(ex)
        k = next(i for i in range(4) if tgt[i] != 0)
        assert img == (img[k] / tgt[k]) * tgt and img[k] != 0
    assert (sp.Matrix([[0, 0, 1, 1]]) * member) != 0
    # ... yet it is not 5.60: the fourth back corner does not reach the viewport corner
    img = sp.Matrix([[-1, -1, 1, 1]]) * member
    assert [img[i] / img[3] for i in range(3)] == [sp.Rational(-1, 3), sp.Rational(-1, 3), 1]
    assert d.result == dv.t_persp().result


def test_rodrigues_is_the_composition_of_axis_rotations():
    assert all(p.holds for p in dv.rodrigues().proofs)


# --- check 1: builders --------------------------------------------------------------------------

def test_every_renderer_builder_equals_its_derivation_exactly():
    results = ck.check_builders(random.Random(3), samples=2)
    assert [r.subject for r in results if r.verdict != ck.AGREES] == []
    assert len(results) == len(ck.BUILDER_CASES)


def _bad_frustum(kind: str):
    def draw(rng):
        vals, call = ck._draw_frustum(rng)

        def wrong():
            m = call().copy()
            if kind == "sign":
                m[0, 2] = -m[0, 2]
            elif kind == "transpose":
                m = m.T.copy()
            else:   # near and far swapped
                l, r, b, t, n, f = (vals[s] for s in (dv.left, dv.right, dv.bottom, dv.top, dv.near, dv.far))
                m = tf.frustum(EXACT, l, r, b, t, f, n)
            return m
        return vals, wrong
    return draw


@pytest.mark.parametrize("kind", ["sign", "transpose", "swap"])
def test_a_wrong_builder_is_caught_with_a_correct_counterexample(kind):
    case = ck.BuilderCase("bad frustum", "frustum", _bad_frustum(kind))
    r = ck.check_builder(case, random.Random(11), samples=3)
    assert r.verdict == ck.DISAGREES
    cx = r.counterexample
    vals = {k: q(v) for k, v in cx["parameters"].items()}
    l, r_, b, t, n, f = (vals[k] for k in ("left", "right", "bottom", "top", "near", "far"))
    good = tf.frustum(EXACT, l, r_, b, t, n, f)
    bad = good.copy()
    if kind == "sign":
        bad[0, 2] = -bad[0, 2]
    elif kind == "transpose":
        bad = good.T
    else:
        bad = tf.frustum(EXACT, l, r_, b, t, f, n)
    point = [q(v) for v in cx["point"]["point"]]
    expected = [q(v) for v in cx["point"]["expected"]]
    assert project(good, point) == expected             # the derivation's promise holds for glFrustum
    got = project(bad, point)
    assert got != expected and got == [q(v) for v in cx["point"]["got"]]   # and the report says what happens


# --- check 2: printed matrices ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def printed_results():
    return {r.subject: r for r in ck.check_printed(random.Random(5), samples=3)}


def test_seed002_printed_ortho_is_reported_with_a_point_in_the_wrong_place(printed_results):
    r = printed_results["002-ortho vs ortho"]
    assert r.verdict == ck.EXPECTED
    assert r.details["differing_entries"] == [[1, 4], [3, 4]]
    assert r.details["printed_entries"]["1,4"] == "-1"   # -(right - left)/(right - left)
    readings = {x["reading"]: x["z_after_divide"] for x in r.details["readings"]}
    assert readings["near and far as signed z values: the near plane z = near"] == "1"
    assert readings["near and far as distances (glOrtho): the near plane z = -near"] == "(far + 3*near)/(far - near)"
    cx = r.counterexample
    assert cx["parameters"] == {"left": "1", "right": "3", "bottom": "-1", "top": "1", "near": "1", "far": "3"}
    names = {"left": dv.left, "right": dv.right, "bottom": dv.bottom, "top": dv.top, "near": dv.near, "far": dv.far}
    pm = ck.printed_matrix(pr.printed("002-ortho"), {str(s): s for s in names.values()})
    num = pm.subs({names[k]: sp.Rational(v) for k, v in cx["parameters"].items()})
    assert project(num, [1, -1, -1, 1]) == [0, -1, 3]
    assert project(tf.ortho(EXACT, 1, 3, -1, 1, 1, 3), [1, -1, -1, 1]) == [-1, -1, -1]
    assert cx["point"]["got"] == ["0", "-1", "3"]


def test_seed003_misprints_are_found_where_registered(printed_results):
    r530 = printed_results["003-5.30 vs rodrigues"]
    assert r530.verdict == ck.EXPECTED and r530.details["differing_entries"] == [[2, 3]]
    # the counterexample: e_y rotated by 90 degrees about (1, 2, 2)/3 must keep its length
    got = [q(v) for v in r530.counterexample["point"]["got"][:3]]
    exp = [q(v) for v in r530.counterexample["point"]["expected"][:3]]
    assert sum(v * v for v in exp) == 1 and sum(v * v for v in got) != 1
    r551 = printed_results["003-5.51 vs t_norm_perspective"]
    assert r551.verdict == ck.EXPECTED and r551.details["differing_entries"] == [[1, 1], [2, 2]]
    got = r551.counterexample["point"]["got"]
    assert got[0].startswith("-") and not r551.counterexample["point"]["expected"][0].startswith("-")


def test_all_other_printed_matrices_agree(printed_results):
    assert {k for k, r in printed_results.items() if r.verdict != ck.AGREES} == {
        "002-ortho vs ortho", "003-5.30 vs rodrigues", "003-5.51 vs t_norm_perspective"}


def test_a_new_misprint_is_a_disagreement_and_a_stale_finding_too():
    p = pr.printed("002-frustum")
    rows = [list(r) for r in p.entries]
    rows[2][2] = "(F + N)/(F - N)"        # sign lost
    bad = ck.check_printed_one(dataclasses.replace(p, entries=tuple(map(tuple, rows))), random.Random(1))[0]
    assert bad.verdict == ck.DISAGREES and bad.details["differing_entries"] == [[3, 3]]
    assert bad.counterexample["point"]["expected"][2] in ("-1", "1")
    fixed = [list(r) for r in pr.printed("002-ortho").entries]
    fixed[0][3], fixed[2][3] = "-(right + left)/(right - left)", "-(far + near)/(far - near)"
    stale = ck.check_printed_one(dataclasses.replace(pr.printed("002-ortho"), entries=tuple(map(tuple, fixed))),
                                 random.Random(1))[0]
    assert stale.verdict == ck.DISAGREES and "stale" in stale.summary


# --- check 3: conventions ------------------------------------------------------------------------

def test_conventions_are_proved_for_the_whole_pipeline():
    results = ck.check_conventions()
    assert [r.verdict for r in results] == [ck.AGREES] * 5


def test_the_pipeline_proof_would_catch_a_missing_transpose():
    t_v = dv.textbook_perspective().result.subs({dv.V_x: 0, dv.V_y: 0, dv.V_sx: 2, dv.V_sy: 2})
    assert not dv.is_zero_matrix(ck.gl_from_textbook(t_v) - (t_v * ck.DEPTH_ROW))


# --- check 4: Mesa -------------------------------------------------------------------------------

def test_round_f32_is_correct_rounding_without_double_rounding():
    rng = random.Random(7)
    for _ in range(200):
        v = Fraction(rng.randint(1, 10 ** 12), rng.randint(1, 10 ** 12)) * (rng.choice((-1, 1)))
        r = round_f32(v)
        for nb in (np.nextafter(r, F32(np.inf)), np.nextafter(r, F32(-np.inf))):
            assert abs(Fraction(float(r)) - v) <= abs(Fraction(float(nb)) - v)
    # a value just above a float32 midpoint whose float64 rounding lands exactly on the midpoint
    mid = Fraction(1) + Fraction(1, 2 ** 24)
    assert round_f32(mid + Fraction(1, 2 ** 60)) == np.nextafter(F32(1), F32(2))
    assert round_f32(mid) == F32(1)   # ties to even


def test_mesa_model_frustum_near_far_1e6_apart_is_777212_ulp_off_the_exact_matrix():
    err, m = mesa.mesa_model("frustum", (-1.0, 1.0, -1.0, 1.0, 1.0, 1.0 + 1e-6))
    exact = mesa.exact_formula("frustum", (-1.0, 1.0, -1.0, 1.0, 1.0, 1.0 + 1e-6))
    assert err == 0 and ulp_distance(m[2, 2], round_f32(exact[2][2])) == 777212
    assert mesa.gl_error("frustum", (1.0, 1.0 + 1e-8, -1.0, 1.0, 1.0, 10.0)) == mesa.GL_INVALID_VALUE


def test_mesa_readback_equals_the_float32_model(full_run):
    _, doc, _ = full_run
    head = next(c for c in doc["checks"] if c["check"] == "4-mesa" and "OSMesa" in c["subject"])
    if head["verdict"] == ck.SKIPPED:
        pytest.skip(head["summary"])
    assert head["verdict"] == ck.AGREES
    rows = {r["case"]: r for r in doc["mesa"]}
    assert len(rows) == 15 and all(r["readback_equals_model"] for r in rows.values())
    assert rows["frustum-near-far-1e-6"]["max_ulp_vs_exact"] == 777212
    assert rows["frustum-near-far-1e-6"]["max_ulp_vs_inputs32"] == 0
    assert rows["frustum-lr-1e-8-at-1"]["gl_error_readback"] == mesa.GL_INVALID_VALUE


# --- check 5: conditioning ------------------------------------------------------------------------

def test_conditioning_errors_stay_within_the_first_order_bound_and_show_the_far_plane_moving():
    e = next(x for x in cond.EXTREMES if x.name == "frustum near=1 far=1+1e-6")
    row = cond.evaluate_extreme(e)
    assert row["problems"] == []
    assert 0.04 < row["float32_worst_rel_error"] < 0.06 and row["float64_worst_rel_error"] < 1e-12
    assert 0.09 < row["float32_corner_error"] < 0.1     # the far plane lands at z = 1.097, not 1


def test_conditioning_catches_an_evaluation_that_is_not_the_formula(monkeypatch):
    real = cond._build

    def off(e, prec):
        m = np.array(real(e, prec), copy=True)
        m[0, 0] = m[0, 0] * (1 + 1e-5)
        return m
    monkeypatch.setattr(cond, "_build", off)
    row = cond.evaluate_extreme(cond.EXTREMES[0])
    assert row["problems"] and "entry (1,1)" in row["problems"][0]


# --- user --check files ---------------------------------------------------------------------------

@pytest.mark.parametrize("name, code", [("frustum_conditions.toml", 0), ("textbook_persp.toml", 0),
                                        ("seed002_printed_ortho.toml", 1), ("swapped_near_far.toml", 1)])
def test_example_check_files(name, code):
    res = runner.invoke(app, ["matrices", "--check", str(EXAMPLES / name)])
    assert res.exit_code == code, res.output


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.toml"
    p.write_text(text)
    return p


FRUSTUM_ROWS = [["2*n/(r - l)", "0", "(r + l)/(r - l)", "0"], ["0", "2*n/(t - b)", "(t + b)/(t - b)", "0"],
                ["0", "0", "-(f + n)/(f - n)", "-2*f*n/(f - n)"], ["0", "0", "-1", "0"]]
HEAD = ('assume = ["l < r", "b < t", "0 < n < f"]\nclaims = "frustum"\n'
        '[claim_args]\nleft = "l"\nright = "r"\nbottom = "b"\ntop = "t"\nnear = "n"\nfar = "f"\n')


def _toml_matrix(rows) -> str:
    return "matrix = [\n" + "".join("  [" + ", ".join(f'"{e}"' for e in r) + "],\n" for r in rows) + "]\n"


@pytest.mark.parametrize("kind", ["sign", "transpose", "swap"])
def test_a_wrong_user_matrix_is_caught_with_a_correct_counterexample(tmp_path, kind):
    rows = [list(r) for r in FRUSTUM_ROWS]
    if kind == "sign":
        rows[0][2] = "-(r + l)/(r - l)"
    elif kind == "transpose":
        rows = [list(c) for c in zip(*rows)]
    else:
        rows[2][2], rows[2][3] = "-(n + f)/(n - f)", "-2*n*f/(n - f)"
    _, results = run_check(_write(tmp_path, _toml_matrix(rows) + HEAD))
    r = results[0]
    assert r.verdict == ck.DISAGREES and r.counterexample and "point" in r.counterexample
    mine = {k: q(v) for k, v in r.counterexample["parameters"].items()}
    user = sp.Matrix([[sp.sympify(e) for e in row] for row in rows]).subs(
        {sp.Symbol(k): sp.Rational(v.numerator, v.denominator) for k, v in mine.items()})
    p = r.counterexample["point"]
    point, expected = [q(v) for v in p["point"]], [q(v) for v in p["expected"]]
    l, r_, b, t, n, f = (mine[k] for k in "lrbtnf")
    assert project(tf.frustum(EXACT, l, r_, b, t, n, f), point) == expected
    assert project(user, point) == [q(v) for v in p["got"]] != expected


def test_user_conditions_with_for_all_symbols_and_up_to_scale(tmp_path):
    text = _toml_matrix(FRUSTUM_ROWS) + 'assume = ["l < r", "b < t", "0 < n < f"]\n' + (
        '[[conditions]]\npoint = ["x", "y", "-n"]\nmaps_to = ["*", "*", "-1"]\n'
        '[[conditions]]\npoint = ["0", "0", "0", "1"]\nmaps_to = ["0", "0", "-1", "0"]\nup_to_scale = true\n'
        '[[conditions]]\npoint = ["x", "y", "-f"]\nmaps_to = ["*", "*", "-1"]\n')
    _, results = run_check(_write(tmp_path, text))
    assert [r.verdict for r in results] == [ck.AGREES, ck.AGREES, ck.DISAGREES]
    assert results[0].details["proved"] and results[1].details["proved"]
    assert results[2].counterexample["got"][2] == "1"


BAD_FILES = [
    ("matrix = [", "not valid TOML"),
    ('claims = "frustum"\n', "matrix: missing"),
    ('matrix = [["1", "0", "0"], ["0", "1", "0"], ["0", "0", "1"]]\nclaims = "frustum"\n', "matrix: must be 4 rows"),
    (_toml_matrix([["2*n/(", "0", "0", "0"]] + FRUSTUM_ROWS[1:]) + 'claims = "frustum"\n', "matrix[0][0]"),
    (_toml_matrix([["__import__('os')", "0", "0", "0"]] + FRUSTUM_ROWS[1:]) + 'claims = "frustum"\n',
     "matrix[0][0]"),
    (_toml_matrix([["system(1)", "0", "0", "0"]] + FRUSTUM_ROWS[1:]) + 'claims = "frustum"\n', "unknown function"),
    (_toml_matrix(FRUSTUM_ROWS) + 'claims = "frustrum"\n', "claims: unknown matrix"),
    (_toml_matrix(FRUSTUM_ROWS) + 'claims = "frustum"\ncolour = 1\n', "colour: unknown field"),
    (_toml_matrix(FRUSTUM_ROWS) + '[[conditions]]\npoint = ["1", "2"]\nmaps_to = ["*", "*", "1"]\n',
     "conditions[0].point"),
    (_toml_matrix(FRUSTUM_ROWS) + 'claims = "frustum"\n[claim_args]\nzoom = "2"\n', "claim_args.zoom"),
    (_toml_matrix(FRUSTUM_ROWS) + 'assume = ["n"]\nclaims = "frustum"\n', "assume[0]"),
    (_toml_matrix(FRUSTUM_ROWS), "nothing to check"),
]


@pytest.mark.parametrize("text, field", BAD_FILES)
def test_a_bad_check_file_exits_2_with_one_line_naming_file_and_field(tmp_path, text, field):
    p = _write(tmp_path, text)
    with pytest.raises(CheckFileError) as exc:
        load(p)
    assert field in str(exc.value) and str(p) in str(exc.value) and "\n" not in str(exc.value)
    res = runner.invoke(app, ["matrices", "--check", str(p)])
    assert res.exit_code == 2 and res.exception is None or isinstance(res.exception, SystemExit)
    assert "Traceback" not in res.output


def test_a_missing_check_file_exits_2(tmp_path):
    res = runner.invoke(app, ["matrices", "--check", str(tmp_path / "none.toml")])
    assert res.exit_code == 2 and "no such file" in res.output


# --- the command --------------------------------------------------------------------------------

def test_full_run_exits_0_and_writes_json_and_an_offline_html_report(full_run):
    res, doc, page = full_run
    assert res.exit_code == 0, res.output
    assert doc["summary"]["ok"] and "disagrees" not in doc["summary"]["verdicts"]
    findings = {c["subject"] for c in doc["checks"] if c["verdict"] == ck.EXPECTED}
    assert {"002-ortho vs ortho", "003-5.30 vs rodrigues", "003-5.51 vs t_norm_perspective",
            "t_persp_five_point: five-point-determinate"} <= findings
    assert {d["name"] for d in doc["derivations"]} == set(dv.REGISTRY)
    assert "http://" not in page and "https://" not in page and "<script" not in page
    assert "Derivations, step by step" in page and "right - left" in page


def test_a_new_disagreement_exits_1(monkeypatch):
    import conformance.matrices as pkg
    bad = ck.CheckResult("1-builders", "x", ck.DISAGREES, "broken")
    monkeypatch.setattr(pkg, "run_all", lambda **kw: ([bad], [], [], {}))
    res = runner.invoke(app, ["matrices"])
    assert res.exit_code == 1 and "broken" in res.output


def test_bad_samples_option_exits_2():
    assert runner.invoke(app, ["matrices", "--samples", "0"]).exit_code == 2


def test_the_page_escapes_what_it_shows(full_run):
    from conformance.matrices import report
    _, doc, _ = full_run
    doc = json.loads(json.dumps(doc))
    doc["checks"][0]["summary"] = "<b>x</b>"
    page = report.html_page(doc)
    assert "&lt;b&gt;x&lt;/b&gt;" in page and '<pre class="formula">' in page and "http://" not in page
