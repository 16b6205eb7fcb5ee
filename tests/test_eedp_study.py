"""The uncapped reference of the EEDP fits, and `cosmos eedp study` (cosmos/eedp_study.py)."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pinocchio as pin
import pytest

from cosmos import eedp_study as S
from cosmos.cli import main
from cosmos.control import approximation as A
from cosmos.control.controller import MAX_INERTIA
from cosmos.robot import puma560


@pytest.fixture(scope="module")
def robot():
    arm = puma560()
    arm.set_tool((0.0, 0.0, 0.0))
    return arm


def independent_inertia(robot, q):
    """Lambda and J A^-1 J^T of the flange at q, from Pinocchio's CRBA and Jacobian alone."""
    model, data = robot.model, robot.model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    J = pin.getFrameJacobian(model, data, robot.tool_frame, pin.LOCAL_WORLD_ALIGNED)
    inverse = J @ np.linalg.solve(M, J.T)
    return np.linalg.inv(inverse), inverse


def scaled_top_eigenvalue(Lam):
    return float(np.linalg.eigvalsh(Lam / np.outer(A.SCALE, A.SCALE)).max())


# -- the reference: uncapped -----------------------------------------------------------------

def test_the_reference_cap_is_the_controllers():
    assert A.REFERENCE_MAX_INERTIA == MAX_INERTIA == 1e5


def test_where_the_old_200_kg_cap_acted_the_values_are_now_the_uncapped_eedps(robot):
    """|q5| from 20 to 24 deg: the scaled Lambda's largest eigenvalue is over 200 kg there."""
    rng = np.random.default_rng(4)
    domain = A.Domain(q5=(math.radians(20.0), math.radians(24.0)))
    qs = domain.sample(6, rng)
    values = A.exact_values(robot, qs)
    Lam, inverse = A.inertia_values(robot, qs)
    for q, row, lam_row, inv_row in zip(qs, values, Lam, inverse, strict=True):
        exact, exact_inverse = independent_inertia(robot, q)
        upper = exact[tuple(np.array(A.UPPER).T)]
        np.testing.assert_allclose(row[:A.N_LAMBDA], upper, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(lam_row, upper, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(inv_row, exact_inverse[tuple(np.array(A.UPPER).T)],
                                   rtol=1e-9, atol=1e-12)
        assert 200.0 < scaled_top_eigenvalue(exact) < 1e3


def test_every_sample_a_fit_evaluates_is_uncapped(robot, monkeypatch):
    """The samples of PolynomialEEDP.fit down to |q5| = 20 deg, where the old 200 kg cap acted:
    the largest eigenvalue, found independently, is over 200 kg and far under the cap."""
    seen = []

    def recording(robot_, qs):
        seen.append(qs.copy())
        return exact_values(robot_, qs)

    exact_values = A.exact_values
    monkeypatch.setattr(A, "exact_values", recording)
    wide = A.Domain(q5=(math.radians(20.0), math.radians(95.0)))  # (the domain until now)
    A.PolynomialEEDP.fit(robot, 1, 4, wide, samples=12)  # (|q5|'s nodes: 20 and 95 deg)
    qs = np.concatenate(seen)
    assert len(qs) == 16 * 12
    assert min(abs(qs[:, 4])) == pytest.approx(math.radians(20.0))  # (a node on the edge)
    tops = [scaled_top_eigenvalue(independent_inertia(robot, q)[0]) for q in qs]
    assert 200.0 < max(tops) < A.REFERENCE_MAX_INERTIA / 100


def test_a_domain_reaching_into_the_cap_is_refused(robot):
    near = A.Domain(q5=(math.radians(0.2), math.radians(1.0)))
    with pytest.raises(A.CappedSamples, match=r"the domain reaches too near the wrist's"):
        A.TableEEDP.fit(robot, 2, near)
    with pytest.raises(A.CappedSamples, match=r"^30 of the 30 samples are where the inertia "
                       r"cap \(100000 kg\) acts"):
        A.PolynomialEEDP.fit(robot, 1, 2, near)
    qs = A.Domain().sample(5, np.random.default_rng(1))
    qs[[1, 3], 4] = math.radians(0.5)  # two of five at the wrist singularity
    qs[2, 2] = math.radians(-87.5)  # one at the straight elbow
    with pytest.raises(A.CappedSamples) as caught:
        A.exact_values(robot, qs)
    assert caught.value.count == 3
    assert "3 of the 5 samples" in str(caught.value)
    with pytest.raises(A.CappedSamples, match="3 of the 5"):
        A.inertia_values(robot, qs)


# -- the study measures the fits the sources make --------------------------------------------

def test_the_study_fits_lambda_as_the_polynomials_do(robot):
    domain = S.domain_of(-150.0, 40.0)
    poly = A.PolynomialEEDP.fit(robot, 2, 2, domain, seed=3)
    q4, q5, scale, fits = A.fit_nodes(robot, [2], 2, domain, S._inertias, None,
                                      np.random.default_rng(3))
    np.testing.assert_array_equal(q4, poly.q4)
    np.testing.assert_array_equal(scale, poly.scale)
    np.testing.assert_allclose(fits[2][..., :A.N_LAMBDA], poly.coefficients[..., :A.N_LAMBDA],
                               rtol=1e-5, atol=1e-4)
    qs = domain.sample(20, np.random.default_rng(8))
    rz = A.wrist_coordinates(robot, qs)
    evaluated = A.evaluate_nodes(qs, rz, q4, q5, fits[2], scale, 2)[:, :A.N_LAMBDA]
    by_source = np.array([poly.values(q, r)[:A.N_LAMBDA] for q, r in zip(qs, rz, strict=True)])
    np.testing.assert_allclose(evaluated, by_source, rtol=1e-6, atol=1e-6)


def test_the_studys_table_error_is_that_of_a_table_of_the_grid(robot):
    domain = S.domain_of(-180.0, 60.0)
    table = A.TableEEDP.fit(robot, 3, domain)
    qs = domain.sample(30, np.random.default_rng(9))
    looked_up = np.array([table.values(q, np.zeros(2))[:A.N_LAMBDA] for q in qs])
    Lam, _ = A.inertia_values(robot, S._nearest_grid(domain, 3, qs))
    np.testing.assert_allclose(Lam, looked_up, rtol=1e-6, atol=1e-5)


# -- cosmos eedp study --quick -----------------------------------------------------------------

@pytest.fixture(scope="module")
def quick():
    """The quick study's results (two domains, k = 1..4), and its table as text."""
    results = S.study(S.QUICK)
    out = io.StringIO()
    S.write_table(out, results, S.QUICK)
    return results, out.getvalue()


def rows(text, quantity):
    """{domain: [errors %: k=1..4, T4, T8, T16, n3, n4, T8/k=3]} of one table of the output."""
    block = text.split(f"\n{quantity}: ")[1].split("\n\n")[0]
    found = {}
    for line in block.splitlines()[3:]:
        name, numbers = line[:26].strip(), line[26:].split()
        found[name] = [float(x) for x in numbers[2:]]
    return found


def test_the_quick_study_tables_a_row_per_domain_with_the_expected_trends(quick):
    results, text = quick
    assert [r.name for r in results] == [
        "q3 <= -120, |q5| >= 20", "q3 <= -120, |q5| >= 60",
        "q3 <= -180, |q5| >= 20", "q3 <= -180, |q5| >= 60"]
    assert "k=1    k=2    k=3    k=4     T4     T8    T16     n3     n4  T8/k=3" in text
    Lam, inverse = rows(text, "Lambda"), rows(text, "its inverse J A^-1 J^T")
    assert list(Lam) == list(inverse) == [r.name for r in results]
    largest, smallest = "q3 <= -120, |q5| >= 20", "q3 <= -180, |q5| >= 60"
    for table in (Lam, inverse):
        for e in table.values():
            assert e[4] > e[5] > e[6] > 0.0  # the table converges with its levels
            assert e[9] == pytest.approx(e[5] / e[2], abs=0.06)  # T8 / k=3, as printed
        assert table[smallest][2] < table[largest][2]  # k = 3: the smaller domain, the better
    for name in Lam:
        e = inverse[name]
        assert e[0] > e[1] > e[2] > e[3]  # the inverse converges with the order
        assert e[2] < Lam[name][2]  # and is fitted better than Lambda
    assert inverse[smallest][3] < 5.0  # k = 4 on the smallest domain: a few %
    # the largest eigenvalue of the scaled Lambda: larger near the wrist singularity
    tops = {r.name: r.max_inertia for r in results}
    assert tops[largest] > 250.0 > 200.0 > tops[smallest]


def test_the_studys_json_holds_the_same_figures(quick):
    results, text = quick
    data = json.loads(json.dumps(S.as_json(results, S.QUICK)))
    assert data["nodes"] == 4 and data["held_out"] == 200
    first = data["domains"][0]
    assert first["q3_max_deg"] == -120.0 and first["abs_q5_min_deg"] == 20.0
    assert first["elbow_margin_deg"] == pytest.approx(32.69)
    printed = rows(text, "Lambda")["q3 <= -120, |q5| >= 20"]
    assert 100 * first["Lambda"]["poly"]["3"] == pytest.approx(printed[2], abs=0.006)
    assert 100 * first["inverse"]["table"]["16"] == pytest.approx(
        rows(text, "its inverse J A^-1 J^T")["q3 <= -120, |q5| >= 20"][6], abs=0.006)
    assert set(first["Lambda"]["at_nodes"]) == {"1", "2", "3", "4"}


def test_the_studys_figure_has_a_curve_per_domain_on_log_axes(quick):
    results, _ = quick
    drawing = S.figure(results, S.QUICK)
    assert len(drawing.axes) == 2
    for axes, title in zip(drawing.axes, ("Lambda", "its inverse J A$^{-1}$ J$^T$"),
                           strict=True):
        assert axes.get_title() == title
        assert axes.get_yscale() == "log"
        labels = [t.get_text() for t in axes.get_xticklabels()]
        assert labels == ["1", "2", "3", "4", "T4", "T8", "T16"]
        curves = [line for line in axes.get_lines() if line.get_marker() == "o"]
        assert len(curves) == len(results) == 4
        assert list(curves[0].get_xdata()) == [1, 2, 3, 4]
        markers = [line for line in axes.get_lines() if line.get_marker() == "s"]
        assert [list(m.get_xdata()) for m in markers] == [[5.0, 6.0, 7.0]] * 4
    legend = [t.get_text() for t in drawing.legends[0].get_texts()]
    assert legend == [r.name for r in results]


def test_cosmos_eedp_study_quick_writes_its_table_and_plot(tmp_path, capsys):
    image = tmp_path / "study.png"
    assert main(["eedp", "study", "--quick", "--plot", str(image)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("EEDP study, PUMA 560 flange: 4 domains (")
    assert len(rows(out, "Lambda")) == 4 and f"plot: {image}" in out
    assert "closed loop" not in out  # (the full study's)
    from matplotlib.image import imread

    pixels = imread(image)
    assert pixels.shape[:2] == (480, 1300)  # 13 x 4.8 in at 100 dpi
    assert image.stat().st_size > 20_000
    drawn = (pixels[..., :3] < 0.9).any(axis=2).mean()
    assert 0.03 < drawn < 0.5  # lines, markers and text on white


@pytest.mark.parametrize(("args", "words"), [
    (["--samples", "5"], "argument --samples: must be 10 to 20000, got 5"),
    (["--samples", "many"], "argument --samples: expected a whole number, got 'many'"),
    (["--nodes", "1"], "argument --nodes: must be 2 to 24, got 1"),
    (["--plot", "NOFOLDER/x.png"], "cannot write 'NOFOLDER/x.png': there is no folder"),
    (["--plot", "FOLDER"], "'' is not an image format"),
    (["--plot", ""], "'' is not an image format"),
    (["--plot", "FOLDER/x.txt"], "'.txt' is not an image format"),
    (["--plot", "FOLDER.png"], "cannot write 'FOLDER.png': it is a folder"),
    (["--quick", "--frobnicate"], "unrecognized arguments: --frobnicate"),
])
def test_bad_options_of_the_study_exit_2_with_a_message(tmp_path, capsys, args, words):
    (tmp_path / "FOLDER.png").mkdir()
    (tmp_path / "FOLDER").mkdir()
    args = [a.replace("NOFOLDER", str(tmp_path / "missing")).replace("FOLDER", str(tmp_path
            / "FOLDER")) if "FOLDER" in a else a for a in args]
    words = words.replace("NOFOLDER", str(tmp_path / "missing"))
    words = words.replace("FOLDER", str(tmp_path / "FOLDER"))
    try:
        status = main(["eedp", "study", *args])
    except SystemExit as stop:
        status = stop.code
    assert status == 2
    err = capsys.readouterr().err
    assert "cosmos: error: " in err and words in err
    assert "Traceback" not in err
