"""The generated articulated-body C: the tracer folds what is known at build time, and the arm's
zeros drop out of its code (qddot itself is checked against Pinocchio in test_pinocchio.py)."""

import math
import re

import pytest

from plant_fmu.urdf.aba_codegen import aba_function
from plant_fmu.urdf.tracer import Code, literal, total
from plant_fmu.urdf.urdf_reader import read_urdf
from tests.plant_fmu.urdf.conftest import SIX_JOINT_ARM
from tests.plant_fmu.urdf.test_pinocchio import twelve_joint_urdf


def test_known_operands_fold_and_only_run_time_ones_emit_lines():
    code = Code()
    x, y = code.var("x"), code.var("y")
    assert (x * 0.0, 0.0 * x, x + 0.0, 0.0 + x, x * 1.0, x - 0.0, x / 1.0) == (0.0, 0.0, x, x, x, x, x)
    assert 2.0 * 3.0 + 0.5 == 6.5 and code.lines == []
    product = x * y
    assert x * y is product and len(code.lines) == 1  # the same operation is one line
    negated = x * -1.0
    assert code.lines[-1] == f"const double {negated.name} = -x;"
    assert total([0.0, x, 0.0, y]).name == code.lines[-1].split()[2]
    assert code.lines[-1].endswith("= x + y;")


def test_only_the_lines_a_result_needs_are_kept():
    code = Code()
    x, y = code.var("x"), code.var("y")
    unused, product = x + y, x * y
    result = product - 2.0
    assert code.needed_lines([result, 1.0]) == [f"const double {product.name} = x * y;",
                                                 f"const double {result.name} = {product.name} - 2.0;"]
    assert unused.name not in " ".join(code.needed_lines([result]))


def test_literals_read_back_exactly():
    for value in (0.1, -2.5e-300, 1.0 / 3.0, 123456789.123):
        assert float(literal(value).strip("()")) == value
    with pytest.raises(ValueError, match="no finite C literal"):
        literal(math.inf)


def operations(c_text):
    return len(re.findall(r"const double t\d+ = ", c_text))


def test_the_arms_zeros_drop_out(tmp_path):
    """The six-joint arm (axes along its frames' axes, diagonal inertias) needs far fewer operations
    than twelve joints of turning axes and full inertias, per joint."""
    six = aba_function(read_urdf(SIX_JOINT_ARM))
    dense = aba_function(read_urdf(twelve_joint_urdf(tmp_path)))
    assert "#define ABA_JOINTS 6" in six and "#define ABA_JOINTS 12" in dense
    assert operations(six) / 6 < 0.6 * operations(dense) / 12
    assert not re.search(r"[*+] 0\.0\b|\b0\.0 [*+]|[*] 1\.0\b|\b1\.0 [*]", six)  # nothing left to fold
