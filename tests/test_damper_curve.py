"""A measured damper curve file: untrusted input refused with one line, the law against np.interp."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

from qcar_fast.damper_curve import MAX_BYTES, MAX_KNOTS, DamperCurve, curve_force
from qcar_fast.model import ParameterError

GOOD = "velocity [m/s],force [N]\n-1.0,-1500\n-0.3,-600\n0,0\n0.1,250\n0.5,1800\n1.5,3000\n"


def write(tmp_path: Path, text: str | bytes, name: str = "curve.csv") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def test_reads_a_curve_and_its_checksum(tmp_path: Path) -> None:
    path = write(tmp_path, "# measured 2026-12\n" + GOOD)
    curve = DamperCurve.from_csv(path)
    assert curve.velocity == (-1.0, -0.3, 0.0, 0.1, 0.5, 1.5)
    assert curve.force == (-1500.0, -600.0, 0.0, 250.0, 1800.0, 3000.0)
    assert curve.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert curve.describe()["damper_file_sha256"] == curve.sha256
    assert curve.max_slope() == pytest.approx(1550 / 0.4)
    # without a header, with a UTF-8 byte-order mark, CRLF line ends
    other = DamperCurve.from_csv(
        write(tmp_path, b"\xef\xbb\xbf" + GOOD.split("\n", 1)[1].replace("\n", "\r\n").encode())
    )
    assert other.velocity == curve.velocity and other.force == curve.force


def test_hinge_form_is_the_piecewise_linear_curve(tmp_path: Path) -> None:
    curve = DamperCurve.from_csv(write(tmp_path, GOOD))
    v, f = np.array(curve.velocity), np.array(curve.force)
    knots, jumps, intercept, slope0 = curve.hinges()
    inside = np.linspace(-1.0, 1.5, 1001)
    np.testing.assert_allclose(curve_force(inside, 1.0, knots, jumps, intercept, slope0), np.interp(inside, v, f),
                               rtol=1e-12, atol=1e-9)  # fmt: skip
    # linear beyond the ends: the end segments continued
    lo, hi = np.array([-3.0, -1.2]), np.array([1.7, 4.0])
    np.testing.assert_allclose(curve_force(lo, 1.0, knots, jumps, intercept, slope0),
                               f[0] + (f[1] - f[0]) / (v[1] - v[0]) * (lo - v[0]), rtol=1e-12)  # fmt: skip
    np.testing.assert_allclose(curve_force(hi, 1.0, knots, jumps, intercept, slope0),
                               f[-1] + (f[-1] - f[-2]) / (v[-1] - v[-2]) * (hi - v[-1]), rtol=1e-12)  # fmt: skip
    assert curve_force(0.0, 2.5, knots, jumps, intercept, slope0) == pytest.approx(0.0, abs=1e-9)
    assert curve_force(0.5, 2.5, knots, jumps, intercept, slope0) == pytest.approx(2.5 * 1800)


BAD = {
    "nan": ("velocity,force\n-1,-100\n0,0\nnan,5\n", "knot 3 (nan, 5.0) is not two finite numbers"),
    "inf": ("-1,-100\n0,0\n1,inf\n", "is not two finite numbers"),
    "velocity order": ("-1,-100\n0,0\n0.5,10\n0.4,20\n", "velocity must increase strictly, but knot 4"),
    "force decreasing": ("-1,-100\n0,0\n0.5,10\n1,5\n", "force must not decrease, but knot 4 has 5 N after 10 N"),
    "no origin": ("-1,-100\n0.5,10\n1,50\n", "must pass through the knot (0 m/s, 0 N)"),
    "offset origin": ("-1,-100\n0,3\n1,50\n", "must pass through the knot (0 m/s, 0 N)"),
    "one knot": ("0,0\n", "1 knots; needs 2"),
    "three columns": ("-1,-100,7\n0,0\n", "line 1 is not two numbers velocity, force"),
    "text": ("-1,-100\n0,zero\n", "line 2 is not two numbers"),
    "bad header": ("speed,load\n-1,-100\n0,0\n", "the header must name velocity and force"),
    "flat": ("-1,0\n0,0\n1,0\n", "the force is constant"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_curves_are_one_line_errors(tmp_path: Path, case: str) -> None:
    text, words = BAD[case]
    with pytest.raises(ParameterError) as err:
        DamperCurve.from_csv(write(tmp_path, text))
    message = str(err.value)
    assert "\n" not in message and words in message and "curve.csv" in message, message


def test_untrusted_files_are_refused_before_reading(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="is a folder, not a file"):
        DamperCurve.from_csv(tmp_path)  # a directory
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with pytest.raises(ParameterError, match=r"is a FIFO \(named pipe\), not a file"):  # would block if opened
        DamperCurve.from_csv(fifo)
    with pytest.raises(ParameterError, match="missing.csv: no such file"):
        DamperCurve.from_csv(tmp_path / "missing.csv")
    big = write(tmp_path, b"0,0\n" * (MAX_BYTES // 4 + 1), "big.csv")
    with pytest.raises(ParameterError, match="is larger than the 1,048,576 bytes such a file may have"):
        DamperCurve.from_csv(big)
    with pytest.raises(ParameterError, match=r"not UTF-8 text \(byte 2 on line 1 is 0xff\)"):
        DamperCurve.from_csv(write(tmp_path, b"0,\xff\n1,1\n", "latin.csv"))
    many = "".join(f"{i},{i}\n" for i in range(MAX_KNOTS + 1))
    with pytest.raises(ParameterError, match=f"more than {MAX_KNOTS} knots"):
        DamperCurve.from_csv(write(tmp_path, many, "many.csv"))
    link = tmp_path / "link.csv"
    link.symlink_to(write(tmp_path, GOOD, "target.csv"))
    assert DamperCurve.from_csv(link).force[-1] == 3000.0  # a link to a regular file is that file
