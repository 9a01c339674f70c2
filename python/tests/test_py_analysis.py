"""tiltswarm.analyze and tiltswarm.Scenario against the offboard CLI: the same object as
`offboard analyze --json`, beta* = 30.43 on the paper's scenario, and the same scenario errors
(file, field, value) raised as ScenarioError."""
import json
import subprocess

import pytest

import tiltswarm
from tiltswarm_testbins import offboard_bin, repo  # noqa: F401 (fixtures)


def cli_analyze(offboard_bin, path, tmp_path):
    r = subprocess.run(
        [str(offboard_bin), "analyze", str(path), "--json", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )
    return r


def test_beta_star_of_the_paper_scenario(repo):
    rep = tiltswarm.analyze(repo / "scenarios" / "paper-linear.toml")
    assert round(rep["beta_star"], 2) == 30.43
    assert rep["critical_channel"] == "yaw"
    assert rep["stable_at_beta"] is True
    # Path graph, leader pinned to agent 1: the eigenvalues of L + P_G are 2 - 2 cos((2k - 1) pi / 13).
    import math

    want = sorted(2 - 2 * math.cos((2 * k - 1) * math.pi / 13) for k in range(1, 7))
    assert sorted(rep["network"]["k_eigenvalues"]) == pytest.approx(want, rel=1e-9)


def test_analyze_is_what_the_cli_prints(repo, offboard_bin, tmp_path):
    for name in ["paper-linear.toml", "paper-case-study.toml"]:
        path = repo / "scenarios" / name
        r = cli_analyze(offboard_bin, path, tmp_path)
        assert r.returncode in (0, 1), r.stderr
        assert tiltswarm.analyze(path) == json.loads(r.stdout)
        assert tiltswarm.Scenario(path).analyze() == json.loads(r.stdout)


def test_dict_and_builtin_scenarios_analyse_as_the_file(repo):
    import tomllib

    path = repo / "scenarios" / "paper-linear.toml"
    d = tomllib.loads(path.read_text())
    assert tiltswarm.analyze(d) == tiltswarm.analyze(path)
    assert tiltswarm.Scenario.builtin("paper-linear").analyze() == tiltswarm.analyze(path)
    # The case study's model file inlined into the built-in copy gives the same analysis.
    assert tiltswarm.Scenario.builtin("paper-case-study").analyze() == tiltswarm.analyze(repo / "scenarios" / "paper-case-study.toml")


def test_scenario_properties(repo):
    s = tiltswarm.Scenario(repo / "scenarios" / "paper-case-study.toml")
    assert (s.name, s.agents, s.plant_kind, s.rate_hz, s.beta) == ("paper-case-study", 6, "sitl", 50.0, 1.0)
    assert s.spawn.shape == (6, 3) and s.k_matrix.shape == (6, 6)
    assert s.neighbours[0] == [(1, 1.0)] and s.pinning[0] == 1.0
    assert [p["name"] for p in s.phases] == ["phase 1", "phase 2"]
    assert s.phases[1]["offsets"].shape == (6, 6)


BAD = [
    # (edit of paper-linear.toml, field named, CLI exit code)
    (lambda t: t.replace("[graph]\n", "[graph]\ncolour = 1\n"), "graph.colour", 2),
    (lambda t: t.replace("beta = 1.0", "beta = -1.0"), "controller.beta", 2),
    (lambda t: t.replace('kind = "path"', 'kind = "tree"'), "graph.kind", 2),
]


@pytest.mark.parametrize("edit, field, code", BAD)
def test_scenario_errors_are_the_clis(repo, offboard_bin, tmp_path, edit, field, code):
    bad = tmp_path / "bad.toml"
    bad.write_text(edit((repo / "scenarios" / "paper-linear.toml").read_text()))
    r = cli_analyze(offboard_bin, bad, tmp_path)
    assert r.returncode == code
    with pytest.raises(tiltswarm.ScenarioError) as e:
        tiltswarm.Scenario(bad)
    assert isinstance(e.value, ValueError)
    assert e.value.file == str(bad)
    assert e.value.field.startswith(field.split(".")[0]) and field.split(".")[-1] in e.value.field
    # The CLI prints exactly the exception's message.
    assert f"offboard: bad scenario: {e.value}" in r.stderr
    with pytest.raises(tiltswarm.ScenarioError):
        tiltswarm.analyze(bad)


def test_other_bad_sources(tmp_path):
    with pytest.raises(tiltswarm.ScenarioError, match="cannot read scenario"):
        tiltswarm.Scenario(tmp_path / "missing.toml")
    with pytest.raises(TypeError, match="scenario"):
        tiltswarm.Scenario(42)
    with pytest.raises(TypeError, match="no TOML form"):
        tiltswarm.Scenario({"name": None})
    with pytest.raises(tiltswarm.ScenarioError) as e:
        tiltswarm.Scenario({"name": "x"})
    assert e.value.file == "<dict>"
    with pytest.raises(ValueError, match="accepted: paper-case-study, paper-linear"):
        tiltswarm.Scenario.builtin("nope")
