"""The JSON report of `sitl paper`, consumed from Python as a researcher would."""

from __future__ import annotations

import os

import pytest

import paper_report

HERE = os.path.dirname(os.path.abspath(__file__))

CONFIG = os.path.join(HERE, "..", "..", "config")


@pytest.fixture(scope="module")
def report():
    sitl = paper_report.default_sitl()
    if not os.path.exists(sitl):
        pytest.fail(f"build the release binaries first: {sitl} is missing")
    return paper_report.load_report(sitl, "paper", config_dir=CONFIG)


def test_report_has_six_runs_and_the_papers_six_cells(report):
    assert report["scenario"] == "paper-circle"
    assert report["plant"] == "paper"
    cells = {(r["controller"], r["perturbed"]) for r in report["runs"]}
    assert cells == {(c, p) for c in ("apid", "sta", "tanh") for p in (False, True)}
    assert len(report["paper_table2"]["runs"]) == 6


def test_no_run_diverges_and_every_index_is_a_finite_non_negative_number(report):
    for run in report["runs"]:
        assert run["diverged"] is False
        for block in ("ise", "iae"):
            assert set(run[block]) == set(paper_report.AXES)
            assert all(0.0 <= v < 1e3 for v in run[block].values())
        assert set(run["chatter"]) == {"u1", "u2", "u3", "u4"}


def test_altitude_ise_is_within_a_factor_of_three_of_table_2(report):
    # The z channel is dominated by the 1 m climb from the ground, which every law flies;
    # the paper's z ISE (0.61 to 1.32) is the one cell family we expect to match closely.
    for (law, _pert), r in paper_report.ratios(report).items():
        assert 1 / 3 < r["z"] < 3, f"{law}: z ISE ratio {r['z']}"


def test_perturbation_raises_the_attitude_ise_of_every_law(report):
    by = {(r["controller"], r["perturbed"]): r["ise"] for r in report["runs"]}
    for law in ("apid", "sta", "tanh"):
        assert by[(law, True)]["roll"] > by[(law, False)]["roll"]


def test_a_seed_changes_the_perturbed_runs(report):
    other = paper_report.load_report(paper_report.default_sitl(), "paper", seed=99,
                                     config_dir=CONFIG)
    a = {(r["controller"], r["perturbed"]): r["ise"]["roll"] for r in report["runs"]}
    b = {(r["controller"], r["perturbed"]): r["ise"]["roll"] for r in other["runs"]}
    for key in a:
        if key[1]:
            assert a[key] != b[key]
        else:
            assert a[key] == b[key]


def test_main_prints_the_ratio_table(capsys):
    assert paper_report.main(["--sitl", paper_report.default_sitl()]) == 0
    out = capsys.readouterr().out
    assert "our ISE / paper's ISE" in out
    assert out.count("\n") >= 8
