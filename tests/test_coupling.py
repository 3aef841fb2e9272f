"""Coupling splines: data reproduction, derivatives against finite differences, range errors."""

import numpy as np
import pytest

from kneeopt.errors import CouplingRangeError, DataFileError
from kneeopt.leg.coupling import Coupling, read_coupling


def test_reproduces_data_points(passive, tmp_path):
    q = passive.q(passive.flexion)
    assert np.allclose(q, passive.values, atol=1e-14)
    # And the file as written: the bundled CSV's numbers come back in SI.
    import csv

    with open(passive.source) as fh:
        rows = list(csv.reader(fh))
    header, first = rows[0], np.array(rows[1], float)
    assert header[0] == "knee_flexion_deg"
    j = header.index("knee_ap_mm")
    assert np.isclose(passive.values[0, passive.names.index("knee_ap")], first[j] * 1e-3)


@pytest.mark.parametrize("fixture", ["passive", "squat_coupling", "wild_coupling"])
def test_derivatives_match_finite_differences(fixture, request):
    c = request.getfixturevalue(fixture)
    lo, hi = c.range
    th = np.linspace(lo + 0.01, hi - 0.01, 57)
    h = 1e-6
    q, G, dG = c.evaluate(th)
    Gfd = (c.q(th + h) - c.q(th - h)) / (2 * h)
    dGfd = (c.evaluate(th + h)[1] - c.evaluate(th - h)[1]) / (2 * h)
    assert np.allclose(G, Gfd, rtol=1e-6, atol=1e-8)
    assert np.allclose(dG, dGfd, rtol=1e-5, atol=1e-6)


def test_out_of_range_is_an_error(passive):
    with pytest.raises(CouplingRangeError, match=r"121 deg is outside.*\[0, 120\].*linear"):
        passive.q(np.radians([10.0, 121.0]))


def test_linear_extrapolation_continues_value_and_slope(passive):
    c = Coupling(passive.names, passive.flexion, passive.values, "linear", "t")
    hi = c.range[1]
    q_end, G_end, _ = c.evaluate(hi)
    q, G, dG = c.evaluate(hi + 0.1)
    assert np.allclose(q, q_end + 0.1 * G_end)
    assert np.allclose(G, G_end) and np.all(dG == 0)


def _write(path, text):
    path.write_text(text)
    return path


def test_bad_coupling_files(passive, tmp_path):
    good = open(passive.source).read().splitlines()
    # NaN: the error names file, line and column.
    rows = good[:]
    cells = rows[3].split(",")
    cells[2] = "nan"
    rows[3] = ",".join(cells)
    p = _write(tmp_path / "nan.csv", "\n".join(rows))
    with pytest.raises(DataFileError, match=r"nan\.csv, line 4, column 'knee_rotation_deg'.*not finite"):
        read_coupling(p)
    # Missing column: names it and the expected header.
    hdr = good[0].split(",")
    drop = hdr.index("patella_si_mm")
    rows = [",".join(c for k, c in enumerate(r.split(",")) if k != drop) for r in good]
    p = _write(tmp_path / "missing.csv", "\n".join(rows))
    with pytest.raises(DataFileError, match=r"missing coupling column for 'patella_si'.*patella_si_mm"):
        read_coupling(p)
    # Non-increasing flexion.
    rows = good[:]
    rows[3], rows[4] = rows[4], rows[3]
    p = _write(tmp_path / "order.csv", "\n".join(rows))
    with pytest.raises(DataFileError, match=r"line 5, column .knee_flexion_deg.*strictly increasing, but 10 does not exceed 15"):
        read_coupling(p)


def test_column_without_unit_is_an_error(passive, tmp_path):
    rows = open(passive.source).read().splitlines()
    rows[0] = rows[0].replace("knee_ap_mm", "knee_ap")
    p = _write(tmp_path / "nounit.csv", "\n".join(rows))
    with pytest.raises(DataFileError, match=r"column 'knee_ap' has no unit.*knee_ap_mm"):
        read_coupling(p)
