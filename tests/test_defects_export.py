"""Issue 29, items 12-16: the exported controller FMU (value references, size limit, validation,
non-finite inputs, the output path, interrupts, a full input map through ``[controller] kind = "fmu"``).

The tests of the generated ``modelDescription.xml`` do not compile; the others
export real FMUs with the system C compiler.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import Counter

import numpy as np
import pytest

from fmus.export import ExportSpec, generate
from lbkan_fmu.controller import LawGains
from lbkan_fmu.networks.kan import KAN

#: 16 edges of 6403 coefficients: 102 448 parameters, past the old blocks of 100 000 references.
BIG = KAN((4, 4), grid_size=6400)


def _references(xml: str) -> list[tuple[str, int]]:
    root = ET.fromstring(xml)
    return [(v.get("name"), int(v.get("valueReference"))) for v in root.find("ModelVariables")]


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
def test_value_references_do_not_overlap_above_99999_parameters(fmi):
    """Item 12: θ̂ of more than 99 999 parameters used to share references with theta / v (FMI 2.0)."""
    assert BIG.num_params > 100_000
    spec = ExportSpec(BIG, np.zeros(BIG.num_params), LawGains(), 1e-3, fmi)
    refs = _references(generate.model_description(spec))
    counts = Counter(vr for _, vr in refs)
    assert [vr for vr, c in counts.items() if c > 1] == []
    by_name = dict(refs)
    if fmi == "2.0":
        theta0 = [by_name[f"theta0[{i}]"] for i in range(1, BIG.num_params + 1)]
        theta = [by_name[f"theta[{i}]"] for i in range(1, BIG.num_params + 1)]
        # each array's scalars are consecutive, and the groups after θ̂ start past its end
        assert np.all(np.diff(theta0) == 1) and np.all(np.diff(theta) == 1)
        assert theta[0] > theta0[-1] and by_name["v[1]"] > theta[-1]
        assert min(vr for name, vr in refs if name.startswith("state_offset")) > theta[-1]
    # the table the C side decodes with is the one the description was written from
    header = generate.model_config_header(spec)
    line = next(ln for ln in header.splitlines() if ln.startswith("#define VR_STARTS "))
    starts = [int(s) for s in line.split(" ", 2)[2].split(", ")]
    assert starts == list(spec.vr_starts()) and starts == sorted(set(starts))


def test_small_exports_keep_their_value_references():
    """Below 100 000 parameters the references are those of every earlier export (VR_BASE * group + i)."""
    net = KAN((4, 6, 4, 4))
    by_name = dict(_references(generate.model_description(ExportSpec(net, np.zeros(net.num_params), LawGains(),
                                                                       1e-3, "2.0"))))
    assert (by_name["x[1]"], by_name["u[4]"], by_name["k_e"], by_name["theta0[1]"], by_name["theta[1]"],
            by_name["state_offset[4]"]) == (100001, 400004, 700000, 1600001, 1700001, 2300004)
