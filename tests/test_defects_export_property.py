"""Property (issue 29): whatever options ``lbkan-fmu fmu export`` gets, it passes every check or says why in one line.

Generated option sets — scenario files from the schema (as
``tests/test_property_cli.py`` draws them) or a few of the export's own
corners (limits, input maps, other networks), ``--controller``, ``--seed``,
``--init``, ``--fmi``, ``--out`` (``/proc``, ``/sys``, folders, missing
folders, other suffixes) and ``--cc`` — either export (exit 0: the file is
there, a zip with ``modelDescription.xml`` that passes the checks of
``fmpy.validation.validate_fmu``) or exit 2 with one error line and no file.
Every check comes before the compile (issue 29 item 14), so the compiler is
stubbed (``fmus.export.package_fmu.compile_sources`` writes a placeholder library)
and the run stays in-process.  ``LBKAN_PROPERTY_EXAMPLES`` sets the number of
examples (default 50).
"""

from __future__ import annotations

import contextlib
import io
import os
import zipfile

import numpy as np
import pytest
import tomli_w

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings, strategies as st  # noqa: E402

from cosim.cli import _main  # noqa: E402
from fmus.export import package_fmu as build  # noqa: E402
from tests.test_property_cli import scenarios  # noqa: E402

B = [[1.0, 0.2, 0.0, 0.0], [0.0, 1.0, 0.1, 0.0], [0.0, 0.0, 1.0, 0.0], [0.1, 0.0, 0.0, 1.0]]
#: The export's own corners: what it compiles in (maps, limits, state maps, other networks), valid or not.
CORNERS = [
    {"plant": {"u_min": [-6.0], "u_max": [6.0]}},
    {"plant": {"u_min": [-6.0], "u_max": [6.0], "input_matrix": B}},
    {"plant": {"input_matrix": [[1.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0],
                                [0.0, 0.0, 0.0, 1.0]]}},                   # singular
    {"plant": {"input_scale": [1.2, 0.8, 1.0, 1.5], "input_offset": [0.1]}},
    {"plant": {"u_min": [1.0], "u_max": [-1.0]}},
    {"plant": {"adapt_saturated": "continue", "u_max": [2.0]}},
    {"controller": {"kind": "lqr"}},
    {"controller": {"kind": "fmu", "fmu": "nowhere.fmu"}},
    {"controller": {"lbkan": {"widths": [4, 3, 4], "grid_size": 2, "grid_ranges": [[-8.0, 8.0], [-2.0, 2.0]]}}},
    {"controller": {"lbdnn": {"widths": [4, 7, 4]}, "kind": "lbdnn"}},
    {"controller": {"lblstm": {"units": 3}, "kind": "lblstm"}},
    {"run": {"step": 0.01}},
]


def _mostly(valid, invalid):
    """A valid value three times in four."""
    return st.one_of(st.sampled_from(valid), st.sampled_from(valid), st.sampled_from(valid), st.sampled_from(invalid))


options = st.fixed_dictionaries({}, optional={
    "--controller": _mostly(["lbkan", "lbdnn", "lblstm"], ["lqr", "", "LBKAN", "fmu"]),
    "--seed": _mostly(["0", "7", str(2**32)], ["-1", "x", "1.5", str(2**70)]),
    "--init": st.sampled_from(["missing.npz", "junk.npz", "array.npy", "folder"]),
    "--fmi": _mostly(["2", "3"], ["4", "1", "x", ""]),
    "--out": _mostly(["K.fmu", "sub/K.fmu", "with space.fmu", "existing.fmu"],
                     ["K.zip", "/proc/K.fmu", "/sys/K.fmu", "missing/K.fmu", "folder", "dir.fmu", "", "a_file/K.fmu",
                      "K"]),
    "--cc": _mostly(["gcc", "cc", ""], ["no-such-cc", "   ", "/dev/null"]),
})
documents = st.one_of(st.none(), st.none(), st.sampled_from(CORNERS), scenarios())


def _prepare(tmp):
    np.save(tmp / "array.npy", np.zeros(3))
    for folder in ("folder", "dir.fmu", "sub"):
        (tmp / folder).mkdir()
    (tmp / "junk.npz").write_text("not a zip")
    (tmp / "a_file").write_text("")
    (tmp / "existing.fmu").write_bytes(b"an earlier export")


def _stub(spec, src, library, compiler):
    library.parent.mkdir(parents=True, exist_ok=True)
    library.write_bytes(b"placeholder: the compiler is stubbed in this test")


def _path(tmp, value: str) -> str:
    return value if not value or value.startswith("/") else str(tmp / value)


@settings(max_examples=int(os.environ.get("LBKAN_PROPERTY_EXAMPLES", "50")), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(doc=documents, opts=options)
def test_export_options_pass_every_check_or_say_why_in_one_line(tmp_path_factory, doc, opts):
    tmp = tmp_path_factory.mktemp("prop")
    _prepare(tmp)
    argv = ["fmu", "export"]
    if doc is not None:
        (tmp / "s.toml").write_text(tomli_w.dumps(doc))
        argv.append(str(tmp / "s.toml"))
    opts = dict(opts)
    opts.setdefault("--out", "K.fmu")
    for key, value in opts.items():
        argv += [key, _path(tmp, value) if key in ("--out", "--init") else value]
    out = _path(tmp, opts["--out"])
    before = sorted(p.name for p in tmp.iterdir())
    err = io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(build, "compile_sources", _stub)
        mp.chdir(tmp)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = _main(argv)
            except SystemExit as exc:           # argparse's own errors
                code = exc.code
    lines = [ln for ln in err.getvalue().splitlines() if ": warning: " not in ln]
    assert code in (0, 2), (argv, err.getvalue())
    event(f"exit {code}")           # --hypothesis-show-statistics: how many exported, how many were refused
    if code == 0:
        assert lines == [], (argv, err.getvalue())
        with zipfile.ZipFile(out) as zf:
            assert "modelDescription.xml" in zf.namelist()
        assert build.problems_of(out) == []
    else:
        assert len(lines) == 1 and lines[0].startswith("lbkan-fmu") and ": error: " in lines[0], (argv, lines)
        assert sorted(p.name for p in tmp.iterdir()) == before, argv       # nothing written, nothing left
        if out.endswith("existing.fmu"):
            assert (tmp / "existing.fmu").read_bytes() == b"an earlier export"
