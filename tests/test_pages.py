"""Every page of every command shares one template and one style (issue 17): the pages of ``conform sweep``,
``bench``, ``matrices`` and ``render-suite``, made by the real commands (the GL backends included, small
inputs), next to a run report and a comparison. Checked as files (the stylesheet, no dict or JSON shown,
numbers for people, every sweep point that is not ok linked to a page that exists, the charts' panels) and
in headless Chromium at 1366 x 768 (no console message, no request off the machine, no table header cut,
nothing wider than the window; ``CONFORM_SCREENSHOTS=DIR`` keeps a screenshot of each)."""

from __future__ import annotations

import json
import os
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from typer.testing import CliRunner

from conformance.cli import app
from conformance.report.templating import counts, human
from conformance.sweeps import SWEEPS, summarize_file
from conformance.sweeps.charts import pair_series, panels
from tests.browser import check_clean, start_chromium, visit
from tests.paths import ROOT, SCENES

STYLE = (ROOT / "conformance" / "templates" / "report.css").read_text()
PAGES = ("sweeps", "bench", "matrices", "render-suite")


def conform(*args: str) -> None:
    res = CliRunner().invoke(app, list(args))
    assert res.exit_code == 0, res.output


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> dict[str, Path]:
    """Each command's page, written once: two small sweeps (points that are ok, rejected and gl-rejected),
    a benchmark of one scene beside llvmpipe, every matrix check, two scenes of render-suite, and a run and
    its comparison with itself."""
    base = tmp_path_factory.mktemp("pages")
    conform("sweep", "far-near,projection-lr-gap", "--points", "3", "--precisions", "float32,exact",
            "--report", str(base / "sweeps"))
    conform("bench", "--scenes", "small", "--modes", "float64,adaptive", "--repeat", "1", "--report", str(base / "bench"))
    conform("matrices", "--report", str(base / "matrices"))
    conform("render-suite", str(SCENES / "rgb-triangle.toml"), str(SCENES / "line-loop-flat.toml"),
            "--out", str(base / "suite"))
    conform("run", str(SCENES / "rgb-triangle.toml"), "--report", str(base / "run"))
    conform("compare", str(base / "run"), str(base / "run"), "--out", str(base / "compare"))
    return {"base": base, "sweeps": base / "sweeps" / "sweeps.html", "bench": base / "bench" / "bench.html",
            "matrices": base / "matrices" / "matrices.html", "render-suite": base / "suite" / "index.html"}


class Page(HTMLParser):
    """A page's visible text, stylesheets (linked and inline) and links."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.text: list[str] = []
        self.styles: list[str] = []
        self.sheets: list[str] = []
        self.links: list[tuple[str, str]] = []  # (href, the row's classes)
        self._in: list[str] = []
        self._row = ""
        self.feed(path.read_text())

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self._in.append(tag)
        if tag == "tr":
            self._row = a.get("class") or ""
        if tag == "link" and a.get("rel") == "stylesheet":
            self.sheets.append(a["href"])
        if tag == "a" and a.get("href"):
            self.links.append((a["href"], self._row))

    def handle_endtag(self, tag):
        if tag == "tr":
            self._row = ""
        while self._in and self._in.pop() != tag:
            pass

    def handle_data(self, data):
        where = self._in[-1] if self._in else ""
        if where == "style":
            self.styles.append(data)
        elif where not in ("script", "title"):
            self.text.append(data)

    @property
    def visible(self) -> str:
        return " ".join(" ".join(self.text).split())


def test_human_numbers_and_counts():
    assert [human(v) for v in (1e15, 1000000000000000.0, 0.001, -1e-6, 1.000001, 0.0, 100000.0)] == \
        ["1e15", "1e15", "0.001", "-1e-6", "1.000001", "0", "100000"]
    assert human(1234567.0, 3) == "1.23e6" and human(1234567) == "1\u202f234\u202f567" and human(None) == "–"
    assert counts({"rejected": 1, "ok": 15}) == "15 ok, 1 rejected"


def test_every_page_of_every_command_has_the_one_stylesheet(out):
    """A page of one file carries report.css inline; the run report's pages link their copy of it."""
    html = sorted(out["base"].rglob("*.html"))
    assert {p.name for p in html} >= {"sweeps.html", "bench.html", "matrices.html", "index.html"}
    assert len(html) >= 10  # the four pages, the run report, the comparison, the sweep points' reports
    for path in html:
        page = Page(path)
        linked = [(path.parent / href).read_text() for href in page.sheets]
        assert linked == [STYLE] or (not linked and any(STYLE.strip() in s for s in page.styles)), path


@pytest.mark.parametrize("name", PAGES)
def test_no_dict_or_json_on_the_page(out, name):
    text = Page(out[name]).visible
    assert '{"' not in text and "{'" not in text, re.findall(r".{40}\{[\"'].{40}", text)


def test_numbers_for_people(out):
    sweeps, matrices = Page(out["sweeps"]).visible, Page(out["matrices"]).visible
    assert "1e15 ok" in sweeps and "1000000000000000" not in sweeps  # the point far/near = 1e15 and its status
    assert "-1e-6, 1e-6, -1e-6, 1e-6, 1e-6, 1e6" in matrices and "1000000.0" not in matrices
    assert "3 points: 1 gl-rejected, 1 ok, 1 rejected" in sweeps  # counts, not {"ok": 1, ...}


def test_every_sweep_point_that_is_not_ok_links_to_its_scene_page(out):
    report = out["sweeps"].parent
    statuses = {}
    for name in ("far-near", "projection-lr-gap"):
        for line in (report / f"sweep-{name}.jsonl").read_text().splitlines()[1:]:
            rec = json.loads(line)
            statuses[(name, rec["key"])] = rec["status"]
    not_ok = [k for k, st in statuses.items() if st != "ok"]
    assert len(not_ok) == 3  # far-near 1 and projection-lr-gap 0 rejected, projection-lr-gap 1e-8 gl-rejected
    page = Page(out["sweeps"])
    rows = [href for href, row in page.links if "not-ok" in row and not href.startswith("#")]
    assert len({h.split("/scenes/")[1] for h in rows}) == len(not_ok)
    for href in rows:
        target = report / href
        assert target.is_file(), href
        assert "rerun alone" in target.read_text()  # a run report's scene page


def test_the_sweep_chart_leaves_out_all_zero_panels_and_draws_a_gl_pair_once(out):
    s = summarize_file(SWEEPS["far-near"], out["sweeps"].parent / "sweep-far-near.jsonl")
    drawn, skipped = panels(s)
    assert ("color", "mismatch") not in [(k, v) for k, v, _ in drawn]
    assert any("'mismatch': all 3 points exactly 0" in line for line in skipped)
    assert "all 3 points exactly 0" in Page(out["sweeps"]).visible
    gl_pair = [mode for mode, pair, _ in pair_series(s, "depth", "depth") if pair == "moderngl-osmesa"]
    assert len(gl_pair) == 1


def test_the_bench_page_shows_llvmpipe_as_the_reference(out):
    page = out["bench"].read_text()
    assert '<tr class="reference">' in page and "llvmpipe" in Page(out["bench"]).visible
    assert (out["bench"].parent / "bench.png").stat().st_size > 1000


@pytest.fixture(scope="module")
def laptop():
    driver = start_chromium(1366, 768, viewport=True, hide_scrollbars=True)
    yield driver
    driver.quit()


CUT_HEADERS = "return [...document.querySelectorAll('th')].filter(t => t.scrollWidth > t.clientWidth + 1).map(t => t.textContent)"


@pytest.mark.parametrize("name", PAGES + ("sweep point",))
def test_the_page_opens_clean_in_chromium(out, laptop, name):
    if name == "sweep point":
        href = next(h for h, row in Page(out["sweeps"]).links if "not-ok" in row and "/scenes/" in h)
        path = out["sweeps"].parent / href
    else:
        path = out[name]
    visit(laptop, path)
    check_clean(laptop)
    assert laptop.execute_script(CUT_HEADERS) == []
    assert laptop.execute_script("return document.documentElement.scrollWidth <= window.innerWidth")
    keep = os.environ.get("CONFORM_SCREENSHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        laptop.save_screenshot(str(Path(keep) / f"page-{name.replace(' ', '-')}.png"))
