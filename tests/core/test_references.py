import copy
import math

import numpy as np
import pytest

from controller.reference import ReferenceSample
from core.references import (
    Constant,
    Exponential,
    MinJerk,
    MinJerkSegment,
    Reference,
    ReferenceCsvError,
    Sinusoid,
    SpecError,
    SplineTable,
    load_reference_csv,
    paper_reference,
    reference_from_spec,
)



def assert_matches_central_differences(term, t, orders=(1, 2, 3), h=1e-5, tolerance=1e-6):
    """Each derivative of order k against the central difference (step h, s) of order k − 1.

    Where order k + 1 steps (a segment end, a spline knot) the difference is only O(h) accurate:
    check there with a smaller h and a looser tolerance.
    """
    at, plus, minus = term.derivatives(t), term.derivatives(t + h), term.derivatives(t - h)
    for k in orders:
        difference = (plus[k - 1] - minus[k - 1]) / (2 * h)
        scale = max(1.0, np.max(np.abs(at[k])))
        np.testing.assert_allclose(at[k], difference, rtol=0, atol=tolerance * scale, err_msg=f"order {k}")


# Segments with a touching join (1.5 s), a gap (2.0–2.5 s) and a hold after the end.
SEGMENTS = [
    MinJerkSegment(0.5, 1.5, 0.2, 1.0),
    MinJerkSegment(1.5, 2.0, 1.0, -0.3),
    MinJerkSegment(2.5, 3.0, -0.3, 0.4),
]
SEGMENT_ENDS = np.array([0.5, 1.5, 2.0, 2.5, 3.0])
# A grid that stays clear of the segment ends by more than the difference step.
OFF_GRID = np.linspace(-0.5, 3.5, 801) + 0.0013


@pytest.mark.parametrize(
    "term",
    [Constant(0.3), Exponential(-1.4, 1.0), Exponential(0.6, 4.0), Sinusoid(0.5, 3.0, 0.4), MinJerk(SEGMENTS)],
    ids=["constant", "exponential-1", "exponential-4", "sinusoid", "min_jerk"],
)
def test_analytic_term_derivatives_match_finite_differences(term):
    assert_matches_central_differences(term, OFF_GRID)


def test_min_jerk_derivatives_at_and_around_segment_ends():
    term = MinJerk(SEGMENTS)
    around = np.concatenate([SEGMENT_ENDS + offset for offset in (-1e-2, -1e-3, -1e-4, 1e-4, 1e-3, 1e-2)])
    assert_matches_central_differences(term, around)
    # Exactly at an end, position, velocity and acceleration are continuous ...
    assert_matches_central_differences(term, SEGMENT_ENDS, orders=(1, 2), h=1e-7, tolerance=1e-4)
    # ... while the jerk steps; its value there is the one of the interval that starts there.
    h = 1e-7
    forward = (term.derivatives(SEGMENT_ENDS + h)[2] - term.derivatives(SEGMENT_ENDS)[2]) / h
    np.testing.assert_allclose(term.derivatives(SEGMENT_ENDS)[3], forward, rtol=0, atol=1e-2)


def test_min_jerk_rests_at_endpoints_and_holds_outside_segments():
    term = MinJerk(SEGMENTS)
    for segment in SEGMENTS:
        # At the start, and approaching the end from inside the segment (at the end itself the hold rules).
        start, just_before_end = term.derivatives(np.array([segment.t_start, segment.t_end - 1e-9])).T
        assert start[0] == pytest.approx(segment.q_start, abs=1e-15)
        np.testing.assert_allclose(start[1:3], 0.0, rtol=0, atol=1e-15)
        assert just_before_end[0] == pytest.approx(segment.q_end, abs=1e-12)
        np.testing.assert_allclose(just_before_end[1:3], 0.0, rtol=0, atol=1e-6)
        # By symmetry of the quintic, halfway in time is halfway in position, at peak speed 15/8 · Δq/T.
        middle = term.derivatives(np.array([(segment.t_start + segment.t_end) / 2]))[:, 0]
        rise, duration = segment.q_end - segment.q_start, segment.t_end - segment.t_start
        assert middle[0] == pytest.approx((segment.q_start + segment.q_end) / 2, abs=1e-12)
        assert middle[1] == pytest.approx(15 / 8 * rise / duration, rel=1e-12)
    held = term.derivatives(np.array([-1.0, 0.0, 2.2, 4.0, 100.0]))
    np.testing.assert_allclose(held[0], [0.2, 0.2, -0.3, 0.4, 0.4], atol=1e-12)
    np.testing.assert_array_equal(held[1:], 0.0)


@pytest.mark.parametrize(
    "segments, problem",
    [
        ([], "at least one"),
        ([(1.0, 1.0, 0.0, 1.0)], "after t_start"),
        ([(0.0, 1.0, 0.0, 1.0), (0.9, 2.0, 1.0, 0.0)], "before segment 0 ends"),
        ([(0.0, 1.0, 0.0, 1.0), (1.0, 2.0, 0.5, 0.0)], "segment 0 ends at 1.0 rad"),
        ([(0.0, math.inf, 0.0, 1.0)], "finite"),
    ],
)
def test_min_jerk_rejects_invalid_segments(segments, problem):
    with pytest.raises(ValueError, match=problem):
        MinJerk(segments)


def test_exponential_rejects_growth():
    with pytest.raises(ValueError, match="rate"):
        Exponential(1.0, -1.0)


def test_paper_reference_at_zero_matches_eq_23_by_hand():
    sample = paper_reference()(0.0)
    # qd1(0) = 1.45 − 1.4 + 0.6, qd2(0) = 1.25 + 1 − 0.5; velocities 1.4 − 4·0.6 and −1 + 4·0.5.
    np.testing.assert_allclose(sample.q, [0.65, 1.75], rtol=0, atol=1e-15)
    np.testing.assert_allclose(sample.qd, [-1.0, 1.0], rtol=0, atol=1e-15)
    assert paper_reference().n_joints == 2


def test_paper_reference_follows_eq_23_over_time():
    t = np.linspace(0.0, 10.0, 101)
    q = paper_reference().sample_many(t).q
    expected = [
        [1.45 - 1.4 * math.exp(-x) + 0.6 * math.exp(-4 * x), 1.25 + math.exp(-x) - 0.5 * math.exp(-4 * x)] for x in t
    ]
    np.testing.assert_allclose(q, expected, rtol=0, atol=1e-14)


def test_call_and_sample_many_agree_in_value_and_shape():
    reference = Reference([[Constant(1.0), Sinusoid(0.2, 2.0)], [MinJerk(SEGMENTS)], [Exponential(1.0, 2.0)]])
    t = np.array([0.0, 0.7, 1.5, 2.9])
    many = reference.sample_many(t)
    for i, t_i in enumerate(t):
        one = reference(float(t_i))
        assert isinstance(one, ReferenceSample)  # the type controllers consume
        for field_one, field_many in zip(one, many):
            assert field_one.shape == (3,)
            np.testing.assert_allclose(field_one, field_many[i], rtol=1e-14, atol=1e-14)
    assert many.q.shape == (4, 3)


# --- spec -------------------------------------------------------------------------------------------------

EQ_23_SPEC = {
    "joints": [
        {
            "terms": [
                {"type": "constant", "value": 1.45},
                {"type": "exponential", "amplitude": -1.4, "rate": 1.0},
                {"type": "exponential", "amplitude": 0.6, "rate": 4},
            ]
        },
        {
            "terms": [
                {"type": "constant", "value": 1.25},
                {"type": "exponential", "amplitude": 1.0, "rate": 1.0},
                {"type": "exponential", "amplitude": -0.5, "rate": 4.0},
            ]
        },
    ]
}


def test_spec_of_eq_23_gives_the_paper_reference():
    sample = reference_from_spec(EQ_23_SPEC, 2)(0.0)
    np.testing.assert_allclose(sample.q, [0.65, 1.75], rtol=0, atol=1e-15)
    t = np.linspace(0.0, 5.0, 51)
    for built, paper in zip(reference_from_spec(EQ_23_SPEC, 2).sample_many(t), paper_reference().sample_many(t)):
        np.testing.assert_allclose(built, paper, rtol=0, atol=1e-14)


def test_spec_builds_sinusoid_and_min_jerk_terms():
    spec = {
        "joints": [
            {"terms": [{"type": "sinusoid", "amplitude": 0.5, "omega_rad_s": 2.0, "phase_rad": 0.25}]},
            {
                "terms": [
                    {
                        "type": "min_jerk",
                        "segments": [{"t_start": 1.0, "t_end": 2.0, "q_start": 0.0, "q_end": 0.8}],
                    }
                ]
            },
        ]
    }
    sample = reference_from_spec(spec, 2)(1.5)
    assert sample.q[0] == pytest.approx(0.5 * math.sin(2.0 * 1.5 + 0.25), abs=1e-15)
    assert sample.q[1] == pytest.approx(0.4, abs=1e-15)


def _with(spec, path, value):
    """A copy of spec with the entry at path (keys and indices) replaced, or deleted when value is DELETE."""
    spec = copy.deepcopy(spec)
    node = spec
    for step in path[:-1]:
        node = node[step]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return spec


DELETE = object()
TERM_1_0 = ("joints", 1, "terms", 0)


@pytest.mark.parametrize(
    "spec, key",
    [
        (_with(EQ_23_SPEC, (*TERM_1_0, "type"), "ramp"), "reference.joints[1].terms[0].type"),
        (_with(EQ_23_SPEC, (*TERM_1_0, "value"), "1.25"), "reference.joints[1].terms[0].value"),
        (_with(EQ_23_SPEC, (*TERM_1_0, "value"), True), "reference.joints[1].terms[0].value"),
        (_with(EQ_23_SPEC, (*TERM_1_0, "type"), DELETE), "reference.joints[1].terms[0].type"),
        (_with(EQ_23_SPEC, ("joints", 1, "terms", 1, "rate"), DELETE), "reference.joints[1].terms[1].rate"),
        (_with(EQ_23_SPEC, ("joints", 1, "terms", 1, "rate"), -1.0), "reference.joints[1].terms[1].rate"),
        (_with(EQ_23_SPEC, ("joints", 1, "terms", 1, "amplitud"), 1.0), "reference.joints[1].terms[1].amplitud"),
        (_with(EQ_23_SPEC, ("joints", 0, "terms"), []), "reference.joints[0].terms"),
        (_with(EQ_23_SPEC, ("joints", 0, "terms", 0), 1.45), "reference.joints[0].terms[0]"),
        (_with(EQ_23_SPEC, ("joints", 1), DELETE), "reference.joints"),
        (_with(EQ_23_SPEC, ("joints",), {"terms": []}), "reference.joints"),
        (_with(EQ_23_SPEC, ("joint",), []), "reference.joint"),
        (_with(EQ_23_SPEC, ("csv",), "ref.csv"), "reference"),
        ({}, "reference"),
        (
            {"joints": [{"terms": [{"type": "min_jerk", "segments": [{"t_start": 0, "t_end": 1, "q_start": 0}]}]}] * 2},
            "reference.joints[0].terms[0].segments[0].q_end",
        ),
        (
            {
                "joints": [
                    {
                        "terms": [
                            {
                                "type": "min_jerk",
                                "segments": [
                                    {"t_start": 0, "t_end": 1, "q_start": 0, "q_end": 1},
                                    {"t_start": 0.5, "t_end": 2, "q_start": 1, "q_end": 0},
                                ],
                            }
                        ]
                    }
                ]
                * 2
            },
            "reference.joints[0].terms[0].segments",
        ),
    ],
)
def test_spec_errors_name_the_key_path(spec, key):
    with pytest.raises(SpecError) as caught:
        reference_from_spec(spec, 2)
    assert caught.value.key == key
    assert str(caught.value).startswith(f"{key}: ")
    assert isinstance(caught.value, ValueError)


# --- CSV tables ---------------------------------------------------------------------------------------------

TABLE_T = np.linspace(0.0, 2.0, 21)
TABLE_Q = np.column_stack([np.sin(2 * TABLE_T) ** 2, 1.0 - 0.3 * TABLE_T**2])


def write_table(path, header="t_s,q1_rad,q2_rad"):
    rows = [",".join(repr(float(x)) for x in (t, *q)) for t, q in zip(TABLE_T, TABLE_Q)]
    path.write_text("\n".join(["# a comment", header, *rows, ""]))
    return path


def test_csv_reference_interpolates_the_table_and_holds_outside(tmp_path):
    write_table(tmp_path / "ref.csv")
    reference = reference_from_spec({"csv": "ref.csv"}, 2, base_dir=tmp_path)
    at_knots = reference.sample_many(TABLE_T)
    np.testing.assert_allclose(at_knots.q, TABLE_Q, rtol=0, atol=1e-15)
    before, after = reference.sample_many([-1.0]), reference.sample_many([2.5, 10.0])
    np.testing.assert_allclose(before.q, TABLE_Q[:1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(after.q, TABLE_Q[[-1, -1]], rtol=0, atol=1e-15)
    for outside in (before, after):
        for derivative in outside[1:]:
            np.testing.assert_array_equal(derivative, 0.0)
    # Clamped ends: the velocity is continuous into the holds.
    np.testing.assert_allclose(reference.sample_many([0.0, 2.0]).qd, 0.0, atol=1e-12)


def test_csv_spline_derivatives_match_finite_differences():
    for j in range(TABLE_Q.shape[1]):
        term = SplineTable(TABLE_T, TABLE_Q[:, j])
        between_knots = np.linspace(0.0, 2.0, 401)[1:-1] + 0.0013
        assert_matches_central_differences(term, between_knots)
        # The spline is C² at its knots (inner ones; the ends meet the hold).
        assert_matches_central_differences(term, TABLE_T[1:-1], orders=(1, 2), h=1e-7, tolerance=1e-4)


def test_load_reference_csv_returns_times_and_joint_columns(tmp_path):
    t, q = load_reference_csv(write_table(tmp_path / "ref.csv"))
    np.testing.assert_array_equal(t, TABLE_T)
    np.testing.assert_array_equal(q, TABLE_Q)


@pytest.mark.parametrize(
    "text, line, column, problem",
    [
        ("t,q1\n0,0.1\n1,abc\n", 3, 2, "'abc' is not a number"),
        ("t,q1\n0,0.1\n1,0.2,0.3\n", 3, None, "expected 2 columns"),
        ("t,q1\n0,0.1\n\n0,0.2\n", 4, 1, "does not increase"),
        ("t,q1\n0,nan\n1,0\n", 2, 2, "not finite"),
        ("t,q1\n0,0.1\n1,1e308\n", 3, 2, "an angle \\(rad\\) must be within \\+-1000"),
        ("t,q1\n0,0.1\n1,-1e308\n", 3, 2, "an angle \\(rad\\) must be within \\+-1000"),
        ("t,q1\n0,0.1\n1e308,0.2\n", 3, 1, "a time \\(s\\) must be within \\+-1e\\+06"),
        ("t,q1\n0,0.1\n1e-300,0.2\n", 3, 1, "less than 1e-06 s after the previous row"),
        ("0,0.1\n1,0.2\n", 1, None, "header"),
        ("t\n0\n1\n", 1, None, "joint column"),
        ("t,q1\n0,0.1\n", None, None, "at least 2 data rows"),
        ("# only a comment\n", None, None, "no header"),
    ],
)
def test_load_reference_csv_errors_name_file_line_column(tmp_path, text, line, column, problem):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ReferenceCsvError, match=problem) as caught:
        load_reference_csv(path)
    assert (caught.value.path, caught.value.line, caught.value.column) == (path, line, column)
    assert str(caught.value).startswith(str(path))
    assert isinstance(caught.value, ValueError)


def test_load_reference_csv_missing_file(tmp_path):
    with pytest.raises(ReferenceCsvError, match="cannot read") as caught:
        load_reference_csv(tmp_path / "missing.csv")
    assert caught.value.path == tmp_path / "missing.csv"


def test_csv_spec_checks_the_number_of_joints(tmp_path):
    write_table(tmp_path / "ref.csv")
    with pytest.raises(SpecError) as caught:
        reference_from_spec({"csv": "ref.csv"}, 3, base_dir=tmp_path)
    assert caught.value.key == "reference.csv"
