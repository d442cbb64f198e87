"""The loop's reference as a generated FMU (fmus/export/reference_fmu.py, c/reference.c) against our reference.

Every ``[reference]`` kind is exported and read back through fmpy's
FMU2Slave at the communication points (before the first step, then after
each ``doStep(t, h)``, at its time ``t + h``): the kinds whose arithmetic uses no libm (step, ramp,
square, a CSV file with and without derivative columns) equal
:func:`cosim.loop.reference.reference_for`'s values bit for bit, the
sinusoid and multisine to the last bits of sin/cos.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.config.reference import ReferenceConfig
from cosim.loop.reference import reference_for
from fmus.export.package_fmu import export_fmu, problems_of
from fmus.export.reference_fmu import ReferenceSpec
from tests.fmu_access import instance

N, H, STEPS = 3, 0.01, 1500        # 15 s: every step time, ramp start, square period and file sample passed


def _csv(tmp_path, derivatives: bool) -> str:
    t = np.array([0.5, 1.25, 4.0, 9.5, 11.0])
    rows = ["t," + ",".join(f"xd{i + 1}" for i in range(N))
            + ("," + ",".join(f"xd_dot{i + 1}" for i in range(N)) if derivatives else "")]
    for k, tk in enumerate(t):
        vals = [np.sin(tk + i) * (k + 1) for i in range(N)] + ([np.cos(tk * (i + 1)) for i in range(N)]
                                                              if derivatives else [])
        rows.append(f"{float(tk)!r}," + ",".join(repr(float(v)) for v in vals))
    path = tmp_path / f"ref{int(derivatives)}.csv"
    path.write_text("\n".join(rows) + "\n")
    return str(path)


CASES = {
    "sinusoid": lambda tmp: ReferenceConfig(per_component=True, offset=0.25),
    "step": lambda tmp: ReferenceConfig(kind="step", times=((1.0, 3.0), (2.5,), (0.0, 7.0)),
                                        levels=((1.0, -2.0), (0.5,), (3.0, 1.0)), offset=0.1),
    "ramp": lambda tmp: ReferenceConfig(kind="ramp", slopes=(0.5, -1.0, 2.0), start=2.0, offset=-0.3),
    "square": lambda tmp: ReferenceConfig(kind="square", square_amplitude=(1.0, 2.0, 0.5), period=3.3, duty=0.3,
                                          start=1.0),
    "multisine": lambda tmp: ReferenceConfig(kind="multisine", amplitudes=(1.0, 0.3), frequencies=(0.7, 3.1),
                                             phases=(0.2, 1.0), offset=0.5),
    "file": lambda tmp: ReferenceConfig(kind="file", file=_csv(tmp, False)),
    "file_derivatives": lambda tmp: ReferenceConfig(kind="file", file=_csv(tmp, True)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_reference_fmu_gives_our_reference(case, tmp_path):
    ref = reference_for(CASES[case](tmp_path), N, np.random.default_rng(7))
    fmu = export_fmu(ReferenceSpec(ref.kernel_params(), N), tmp_path / "reference.fmu")
    assert problems_of(fmu) == []
    names = [f"{g}[{i + 1}]" for g in ("xd", "xd_dot") for i in range(N)]
    got, want = [], []
    with instance(fmu, tmp_path) as c:
        c.init()
        for k in range(STEPS + 1):
            if k:
                c.step((k - 1) * H, H)
            got.append(c.get(*names))
            t = (k - 1) * H + H if k else 0.0       # the FMU's time: t + h after doStep(t, h)
            want.append(np.concatenate([a.copy() for a in ref(t)]))
    got, want = np.array(got), np.array(want)
    assert np.ptp(want, axis=0).max() > 0.1              # the signal moves over the run
    if case in ("sinusoid", "multisine"):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    else:
        assert np.array_equal(got, want)
