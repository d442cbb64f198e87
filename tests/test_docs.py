"""The documentation: the README is a front door, and the MkDocs site builds with ``--strict``.

``mkdocs build --strict`` turns every warning into a failure: a broken link or anchor, a docstring
griffe cannot parse as numpydoc, a scenario key its dataclass's docstring does not describe (the key
page is written from the dataclasses by ``docs/_hooks/generate.py``).  Without mkdocs installed
(``pip install ".[docs]"``) the build is skipped, except under CI (``CI=true``), which must build it.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _mkdocs_or_skip() -> None:
    """Skip without the docs extra; under CI (``CI=true``) fail instead."""
    missing = [m for m in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers", "griffe")
               if importlib.util.find_spec(m) is None]
    if missing:
        message = f"the docs extra is not installed ({', '.join(missing)} missing): pip install '.[docs]'"
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must build the documentation site, but {message}")
        pytest.skip(message)


def test_site_builds_strict(tmp_path):
    """``mkdocs build --strict`` succeeds: no warning, the generated pages are there."""
    _mkdocs_or_skip()
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    warnings = [line for line in proc.stderr.splitlines() if "WARNING" in line]
    assert proc.returncode == 0, "mkdocs build --strict failed:\n" + "\n".join(warnings or [proc.stderr[-3000:]])
    keys = (site / "guide" / "scenario-keys" / "index.html").read_text(encoding="utf-8")
    for key in ("state_limit", "adapt_saturated", "grid_ranges", "feedforward"):       # one of each table
        assert f"<code>{key}</code>" in keys, key
    api = (site / "api" / "lbkan_fmu" / "index.html").read_text(encoding="utf-8")
    assert "check_controller" in api


def test_key_page_names_every_dataclass_field():
    """The generated key page has one row per scenario field, described from its class docstring."""
    _mkdocs_or_skip()
    sys.path.insert(0, str(ROOT / "docs" / "_hooks"))
    try:
        import generate
    finally:
        sys.path.pop(0)
    from cosim.config import scenario as sc

    page = generate.scenario_keys_page()
    rows = re.findall(r"^\| `([a-z0-9_]+)` \| [^|]+ \| [^|]+ \| (.*) \|$", page, re.M)
    expected = [f.name for _, _, fields in generate._tables(sc.Scenario, "") for f in fields]
    assert [name for name, _ in rows] == expected
    assert all(meaning.strip() for _, meaning in rows)
    assert "| `step` | number | `0.001` |" in page


def test_readme_is_a_front_door():
    """At most 250 lines, the test command as .ci/run runs it, and nothing that points at ../shared."""
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 250, f"README.md has {len(text.splitlines())} lines (at most 250)"
    assert "../shared" not in text and "/shared/" not in text
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "python -m pytest -n auto" in text and ci.rstrip().splitlines()[-1] == "python -m pytest -n auto"
    assert '".[test,docs]"' in ci


def test_package_never_points_at_shared():
    """A user's clone has no ../shared: no file the package or the scenarios ship names it."""
    offenders = [str(p.relative_to(ROOT)) for top in ("lbkan_fmu", "plants", "fmus", "cosim", "scenarios")
                 for p in (ROOT / top).rglob("*") if p.is_file() and p.suffix in (".py", ".toml", ".md", ".c", ".h")
                 and "../shared" in p.read_text(encoding="utf-8", errors="replace")]
    assert offenders == []


def test_no_figure_is_left_to_measure():
    """Every figure of the README and the site was measured: no placeholder token is left."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    token = "TODO-" + "MEASURE"
    assert [p.relative_to(ROOT).as_posix() for p in pages if token in p.read_text(encoding="utf-8")] == []
