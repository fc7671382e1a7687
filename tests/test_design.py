"""`tracker design`: the search's own route against the library's, the proof, and the command line."""

from dataclasses import replace
import json
import math

import numpy as np
import pytest

from tracker.hexapod.attitude import Convention
from tracker.hexapod.boresight import _signs, max_norm_over_box, worst_vertex_signs
from tracker.hexapod.design import (
    Candidate,
    DesignSettings,
    Mount,
    PassDirections,
    Problem,
    Workspace,
    assess,
    cone_grid,
    evaluate,
    margins,
    monte_carlo,
    objective,
    pass_stretches,
    search,
    symmetry_sector_rad,
    zonotope_max_norm,
)
from tracker.hexapod.geometry import PlatformGeometry
from tracker.hexapod.joints import JointAxis
from tracker.hexapod.platform import Hexapod
from tracker.hexapod.validate import validate_poses

from helpers import run

START = ["--start", "2026-12-14T00:00:00Z"]
# The layout of the probe: R_B 0.66 m, R_p 0.71 m, phi_B 10 deg, phi_p 40 deg, home at 0.9 m
PROBE = PlatformGeometry(0.66, math.radians(10.0), 0.71, math.radians(40.0), (0.0, 0.0, 0.9))
SMALL = DesignSettings(population=4, iterations=6, search_grid=(4, 5), verify_grid=(36, 9), monte_carlo_poses=12,
                       monte_carlo_draws=4)


def cone_problem(settings=SMALL, hexapod=None):
    hexapod = hexapod or Hexapod()
    return Problem(hexapod, Mount(), Workspace(True, hexapod.limits.beta_max_rad), settings)


def brute_max_norm(g):
    vertices = g @ _signs(g.shape[2])
    return np.max(np.hypot(vertices[:, 0], vertices[:, 1]), axis=1)


@pytest.mark.parametrize("k", [1, 2, 6, 11, 14, 20])
def test_the_two_exact_zonotope_routes_agree_with_every_vertex(rng, k):
    g = rng.normal(size=(25, 2, k))
    g[0, :, 0] = 0.0  # a zero generator
    if k > 1:
        g[1, :, 1] = 2.5 * g[1, :, 0]  # two parallel ones
        g[2, :, 1] = -g[2, :, 0]  # and antiparallel
    fast = zonotope_max_norm(g)
    assert fast == pytest.approx(max_norm_over_box(g), rel=1e-13)
    if k <= 14:
        assert fast == pytest.approx(brute_max_norm(g), rel=1e-13)
    s = worst_vertex_signs(g)
    assert np.all(np.abs(s) == 1.0)
    vertex = np.einsum("nak,nk->na", g, s)
    assert np.hypot(vertex[:, 0], vertex[:, 1]) == pytest.approx(fast, rel=1e-13)


@pytest.mark.parametrize("axis", ["normal", "home"])
def test_the_search_route_equals_the_library_route(axis):
    hexapod = Hexapod()
    hexapod = replace(hexapod, limits=replace(hexapod.limits, base_joint_axis=JointAxis(axis),
                                              platform_joint_axis=JointAxis(axis)))
    problem = cone_problem(hexapod=hexapod)
    alpha, beta = cone_grid(problem.workspace.beta_max_rad, 24, 7)
    candidate = Candidate(PROBE)
    metrics = evaluate(problem, candidate.vector()[None], (alpha, beta))
    v = validate_poses(replace(problem.hexapod, geometry=PROBE), alpha, beta, with_geometry=True)
    assert metrics["error"][0] == pytest.approx(v.pointing_error_rad.max(), rel=1e-10)
    assert metrics["total"][0] == pytest.approx(v.pointing_error_with_geometry_rad.max(), rel=1e-10)
    assert metrics["condition"][0] == pytest.approx(v.condition.max(), rel=1e-9)
    assert metrics["length_min"][0] == pytest.approx(v.length_m.min(), rel=1e-13)
    assert metrics["length_max"][0] == pytest.approx(v.length_m.max(), rel=1e-13)
    assert metrics["platform_angle"][0] == pytest.approx(v.joints.platform_angle_rad.max(), rel=1e-12)
    assert metrics["base_angle"][0] == pytest.approx(v.joints.base_angle_rad.max(), rel=1e-12)
    assert metrics["nearest"][0] == pytest.approx(v.joints.nearest_leg_m.min(), rel=1e-12)
    assert metrics["height"][0] == pytest.approx(v.joints.platform_joint_height_m.min(), rel=1e-13)
    assert metrics["fraction_with_geometry"][0] == np.mean(v.pointing_error_with_geometry_rad <= 3.5449124284e-3)
    # a batch of designs is each design alone
    batch = np.stack([candidate.vector(), Candidate(PlatformGeometry()).vector(), candidate.vector()])
    together = evaluate(problem, batch, (alpha, beta))
    alone = evaluate(problem, batch[1:2], (alpha, beta))
    assert together["total"][0] == together["total"][2] == pytest.approx(metrics["total"][0], rel=1e-15)
    assert together["condition"][1] == alone["condition"][0]


def test_the_symmetry_sector_holds_the_whole_circles_worst():
    hexapod = Hexapod(geometry=PROBE, convention=Convention.TILT)
    problem = cone_problem(hexapod=hexapod)
    sector = cone_grid(hexapod.limits.beta_max_rad, 31, 9, symmetry_sector_rad(Convention.TILT))
    circle = cone_grid(hexapod.limits.beta_max_rad, 180, 9)
    x = Candidate(PROBE).vector()[None]
    a, b = evaluate(problem, x, sector), evaluate(problem, x, circle)
    for key in ("error", "condition", "length_min", "length_max", "base_angle", "platform_angle", "nearest"):
        assert a[key][0] == pytest.approx(b[key][0], rel=1e-9), key
    # Table 1's per-leg tolerances differ by ~0.1 %: the geometric part is symmetric to that
    assert a["total"][0] == pytest.approx(b["total"][0], rel=2e-3)
    # the paper convention yaws the platform with alpha: no turn of alpha is a symmetry, the whole circle is searched
    assert symmetry_sector_rad(Convention.PAPER) == 2 * math.pi
    paper = cone_problem(hexapod=replace(hexapod, convention=Convention.PAPER))
    assert evaluate(paper, x, sector)["error"][0] < 0.5 * evaluate(paper, x, circle)["error"][0]


def test_objective_prefers_feasible_designs_and_smaller_errors():
    problem = cone_problem()
    grid = cone_grid(problem.workspace.beta_max_rad, 7, 9, symmetry_sector_rad(Convention.TILT))
    paper, probe = Candidate(PlatformGeometry()).vector(), Candidate(PROBE).vector()
    x = np.stack([paper, probe])
    metrics = evaluate(problem, x, grid)
    absolute, relative = margins(problem, x, metrics)
    assert absolute["base_clearance"][0] < 0 and absolute["condition"][1] > 0  # the paper's platform hits its base
    scores = objective(problem, x, metrics)
    assert scores[0] > 100.0  # infeasible
    # the probe (platform joints at 67 deg, legs 543-1396 mm) is infeasible with 60 deg cones and the paper's
    # stroke, feasible (with the search margin) with 70 deg cones and legs of 450-1500 mm
    assert scores[1] > 100.0 and absolute["platform_joint"][1] < 0 and absolute["stroke"][1] < 0
    wide = cone_problem(hexapod=Hexapod(limits=replace(Hexapod().limits, platform_joint_max_rad=math.radians(70),
                                                       stroke_min_m=0.45, stroke_max_m=1.5)))
    wide_metrics = evaluate(wide, x[1:], grid)
    score = objective(wide, x[1:], wide_metrics)[0]
    _, relative = margins(wide, x[1:], wide_metrics)
    hard = min(relative[c][0] for c in ("stroke", "base_joint", "platform_joint", "leg_clearance", "base_clearance",
                                         "condition", "pointing", "joint_spacing")) - wide.settings.search_margin
    assert score == pytest.approx(-relative["pointing_with_geometry"][0] - 0.1 * min(hard, 0.25), rel=1e-12)
    assert relative["pointing_with_geometry"][0] == pytest.approx((3.5449124284 - 3.99) / 3.5449124284, abs=0.01)


def test_search_is_deterministic_and_improves_on_the_configured_design():
    problem = cone_problem()
    first, record = search(problem)
    again, _ = search(problem)
    assert np.array_equal(first.vector(), again.vector())
    grid = cone_grid(problem.workspace.beta_max_rad, 7, 9, symmetry_sector_rad(Convention.TILT))
    scores = objective(problem, np.stack([problem.configured.vector(), first.vector()]),
                       evaluate(problem, np.stack([problem.configured.vector(), first.vector()]), grid))
    assert scores[1] < scores[0]
    assert record.generations <= SMALL.iterations and record.evaluations > record.population
    for name in problem.searched:
        low, high = SMALL.bounds(name)
        value = first.vector()[list(Candidate(PROBE).describe()).index(name)]
        assert low <= value <= high
    other, _ = search(replace(problem, settings=replace(SMALL, seed=2)))
    assert not np.array_equal(first.vector(), other.vector())


def test_fixed_variables_stay_fixed():
    settings = replace(SMALL, home_height_m=(0.8, 0.8), platform_joint_offset_rad=(0.5, 0.5))
    problem = cone_problem(settings)
    assert "home_height" not in problem.searched and "home_height" in problem.free
    found, _ = search(problem)
    assert found.geometry.home_position_m[2] == 0.8 and found.geometry.platform_joint_offset_rad == 0.5


@pytest.mark.parametrize("with_geometry", [False, True])
def test_monte_carlo_of_the_exact_kinematics_agrees_with_the_linear_bound(with_geometry):
    problem = cone_problem(replace(SMALL, monte_carlo_poses=40, monte_carlo_draws=6))
    mc = monte_carlo(problem, Candidate(PROBE), with_geometry)
    assert mc.poses == 40 and mc.draws == 6
    # exact errors within the first-order worst case up to second order (relative ~ kappa * tolerance / length)
    assert mc.max_ratio <= 1.0 + 1e-2
    assert 1.0 - 1e-2 <= mc.vertex_ratio_min <= mc.vertex_ratio_max <= 1.0 + 1e-2
    assert mc.second_order_scaling == pytest.approx(4.0, abs=0.3)  # the difference is second order
    assert mc.max_error_rad > 0.9 * mc.max_bound_rad  # the worst vertices reach the bound
    assert mc.max_bound_rad == pytest.approx(
        0.48e-3 if not with_geometry else 3.99e-3, rel=0.15)  # the probe: 0.48 mrad, 3.99 mrad


def test_assessment_of_the_paper_platform_reports_its_violations():
    problem = cone_problem()
    a = assess(problem, problem.configured, grid=(72, 17))["cone"]
    assert {"base_joint", "platform_joint", "base_clearance", "pointing"} <= set(a.violated)
    assert a.min_platform_joint_height_m < 0.0  # its platform joints go below the base plane at 40 deg
    assert 0.5 < a.fraction_within_budget < 1.0
    assert a.fraction_within_budget_with_geometry < 0.05


def station_passes():
    """Two synthetic passes: one overhead, one low in the North-West, 1 s apart samples (level frame)."""
    t = np.linspace(-1.0, 1.0, 241)
    overhead = np.stack([np.sin(0.9 * t), np.zeros_like(t) + 0.05, np.cos(0.9 * t)], -1)
    low = np.stack([-np.cos(t) * 0.8, 0.5 + 0.1 * t, np.full_like(t, 0.55)], -1)
    return tuple(PassDirections(name, d / np.linalg.norm(d, axis=1)[:, None], 1.0)
                 for name, d in (("overhead", overhead), ("low", low)))


def test_pass_stretches_end_exactly_at_beta_max_and_follow_the_mount():
    passes = station_passes()
    beta_max = math.radians(40.0)
    stretches, coverage = pass_stretches(passes, Mount().base_from_level(), beta_max)
    assert len(stretches) == 1  # the low pass stays out of an upright cone
    st = stretches[0]
    assert np.all(np.abs(st.beta_rad) <= beta_max)
    assert np.abs(st.edge_beta_rad) == pytest.approx([beta_max, beta_max], abs=1e-12)
    assert 0.0 < coverage < 0.5
    tilted, tilted_coverage = pass_stretches(passes,
                                             Mount(0.0, math.radians(30.0), math.radians(300.0)).base_from_level(),
                                             beta_max)
    assert any(len(s.alpha_rad) for s in tilted) and tilted_coverage > coverage  # the low pass comes into the cone
    thin, _ = pass_stretches(passes, Mount().base_from_level(), beta_max, thin=10)
    assert len(thin[0].alpha_rad) == math.ceil(len(st.alpha_rad) / 10) and thin[0].step_s == 10.0
    assert np.array_equal(thin[0].edge_beta_rad, st.edge_beta_rad)


def test_the_staged_score_decides_every_trial_as_the_whole_score_does():
    """The search's staged score (the cone's ring, the rest of the cone, the passes; a trial stops once its
    bound exceeds its target) against the whole workspace's score of every trial: the same accept/reject
    decision for each, and the same score for each accepted one; the initial population scored whole."""
    from tracker.hexapod.design.search import _bounded_score

    hexapod = Hexapod()
    problem = Problem(hexapod, Mount(), Workspace(True, hexapod.limits.beta_max_rad, station_passes()), SMALL)
    cone = cone_grid(problem.workspace.beta_max_rad, 4, 5, symmetry_sector_rad(hexapod.convention))
    rng = np.random.default_rng(5)
    bounds = np.array([SMALL.bounds(v) for v in problem.searched])
    points = bounds[:, 0] + rng.random((40, len(bounds))) * (bounds[:, 1] - bounds[:, 0])
    points[0] = problem.configured.vector()[:5].clip(bounds[:, 0], bounds[:, 1])
    whole = objective(problem, problem.full_vectors(points), evaluate(problem, problem.full_vectors(points), cone))
    targets, count = [None], [0]
    staged = _bounded_score(problem, cone, 1, count, targets)
    assert np.array_equal(staged(points), whole)  # no targets yet: every trial whole
    best = int(np.argmin(whole))
    assert targets[0][0] == whole[best] and count[0] == 40
    targets[0] = np.quantile(whole, rng.random(40))  # targets that some trials beat and some do not
    trial = staged(points)
    accepted = whole <= targets[0]
    assert 0 < accepted.sum() < 40
    assert np.array_equal(trial <= targets[0], accepted)
    assert np.array_equal(trial[accepted], whole[accepted])
    assert np.all(trial <= whole)  # each rejected trial's score a lower bound of its whole score


def test_design_over_passes_with_a_free_mount_tilt_covers_more():
    hexapod = Hexapod()
    settings = replace(SMALL, population=5, iterations=8)
    problem = Problem(hexapod, Mount(), Workspace(False, hexapod.limits.beta_max_rad, station_passes()), settings,
                      free=("base_radius", "platform_radius", "base_joint_offset", "platform_joint_offset",
                            "home_height", "mount_tilt", "mount_tilt_azimuth"))
    found, _ = search(problem)
    before = assess(problem, problem.configured)["passes"]
    after = assess(problem, found)["passes"]
    assert after.coverage > before.coverage
    assert after.max_speed_m_s is not None and after.max_speed_m_s < hexapod.limits.speed_max_m_s


# --- the command line ---------------------------------------------------------------------------

QUICK = ["--population", "4", "--iterations", "5", "--search-grid", "4,5", "--verify-grid", "36,9", "--monte-carlo",
         "8"]


@pytest.fixture(scope="module")
def quick_design(tmp_path_factory):
    folder = tmp_path_factory.mktemp("design")
    out = folder / "designed.toml"
    from tracker.cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["design", *QUICK, "--out", str(out), "--json", "--accept-violations"])
    return info.value.code, out


def test_the_written_design_is_a_complete_configuration(quick_design, capsys, tmp_path):
    code, out = quick_design
    assert code == 0
    from tracker.cli.config import load_config

    config = load_config(out)
    text = out.read_text()
    assert text.startswith("# Designed by tracker") and "tracker design --population 4" in text
    assert config.geometry != load_config().geometry
    assert config.limits == load_config().limits and config.budget == load_config().budget
    assert config.station.latitude_deg == load_config().station.latitude_deg
    code, stdout, _ = run(capsys, "tolerances", "--config", str(out), "--grid", "12,5", "--json")
    assert code == 0 and json.loads(stdout)["pointing"][0]["actuator_tolerance_mm"] == 0.15
    code, stdout, _ = run(capsys, "plan", "--config", str(out), *START, "--rate", "5",
                          "--out", str(tmp_path / "p.mcap"), "--json")
    assert code in (0, 1) and json.loads(stdout)["pass"]["max_elevation_deg"] > 50


def test_json_report(capsys, tmp_path):
    out = tmp_path / "d.toml"
    code, stdout, err = run(capsys, "design", "--config", "paper", *QUICK, "--out", str(out), "--json",
                            "--accept-violations")
    doc = json.loads(stdout)
    assert code == 0
    for side in ("configured", "designed"):
        cone = doc[side]["cone"]
        for key in ("fraction_within_budget", "fraction_within_budget_with_geometry", "worst_pointing_mrad",
                    "p95_pointing_mrad", "worst_pointing_with_geometry_mrad", "max_condition", "leg_length_range_mm",
                    "max_base_joint_angle_deg", "max_platform_joint_angle_deg", "min_leg_clearance_mm", "margins"):
            assert key in cone, key
        assert set(doc[side]["design"]) >= {"base_radius", "platform_radius", "base_joint_offset", "home_height"}
    assert doc["configured"]["design"]["base_radius"] == 1.5
    assert doc["workspace"]["kind"] == "cone" and doc["workspace"]["passes"] == 0
    assert [m["with_geometry"] for m in doc["proof"]["monte_carlo"]] == [False, True]
    assert doc["feasible"] == (not doc["violated"]) and isinstance(doc["binding"], list)
    assert doc["designed"]["cone"]["fraction_within_budget"] >= doc["configured"]["cone"]["fraction_within_budget"]
    from tracker.cli.config import load_config

    written = load_config(out).geometry
    assert written.base_radius_m == pytest.approx(doc["designed"]["design"]["base_radius"], abs=1e-12)
    assert math.degrees(written.platform_joint_offset_rad) == pytest.approx(
        doc["designed"]["design"]["platform_joint_offset"], abs=1e-9)


def test_a_design_that_cannot_meet_a_limit_says_which_and_exits_1(capsys, tmp_path):
    out = tmp_path / "d.toml"
    # legs of 1 m diameter cannot clear each other within these bounds
    config = tmp_path / "fat.toml"
    from tracker.cli.config import shipped_config_text

    config.write_text(shipped_config_text().replace("leg_diameter_mm = 80.0", "leg_diameter_mm = 1000.0"))
    code, stdout, err = run(capsys, "design", *QUICK, "--config", str(config), "--out", str(out))
    assert code == 1
    assert "blocked by leg_clearance" in stdout and "NO DESIGN MEETS EVERY LIMIT" in stdout
    assert "tracker: error: the best design found violates" in err
    warning = [line for line in out.read_text().splitlines() if line.startswith("# WARNING: this design VIOLATES")]
    assert warning and "leg_clearance" in warning[0]
    code, stdout, err = run(capsys, "design", *QUICK, "--config", str(config), "--out", str(out),
                            "--accept-violations", "--json")
    assert code == 0 and json.loads(stdout)["blocked"][0]["limit"] == "leg_clearance"


@pytest.mark.parametrize("args, message", [
    (["--base-radius", "1.0,0.5"], "--base-radius: bounds are inverted: MIN 1 > MAX 0.5 m"),
    (["--home-height", "-1,0"], "--home-height: every element must be within (0, 50], got (-1.0, 0.0)"),
    (["--platform-offset-deg", "10,70"], "--platform-offset-deg: every element must be within [0, 60]"),
    (["--base-radius", "0.5"], "--base-radius: expected 2 comma-separated numbers"),
    (["--mount-tilt"], "--mount-tilt/--mount-yaw: the cone is the same for every mount"),
    (["--workspace", "passes", "--station", "62,0,100", *START, "--days", "1"], "no pass enters the workspace"),
    (["--workspace", "passes", "--station", "80,0,100", *START, "--days", "1"], "the workspace has no direction"),
    (["--seed", "-1"], "--seed: must be within [0, 4.29497e+09], got -1"),
])
def test_bad_input_is_one_line_exit_2_and_no_file(capsys, tmp_path, args, message):
    out = tmp_path / "d.toml"
    code, stdout, err = run(capsys, "design", *args, "--out", str(out))
    assert code == 2, err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("text, message", [
    ("[limits]\nstroke_min_mm = 900\nstroke_max_mm = 800\n",
     "7: limits.stroke_max_mm: must be > stroke_min_mm (900), got 800"),
    ("[limits]\nplatform_joint_max_deg = 0\n", "6: limits.platform_joint_max_deg: must be within (0, 180], got 0"),
    ("[limits]\nbase_joint_max_deg = -5\n", "6: limits.base_joint_max_deg: must be within (0, 180], got -5"),
    ("[design]\nbase_radius_m = [1.2, 0.4]\n", "6: design.base_radius_m: bounds are inverted: min 1.2 > max 0.4 m"),
    ("[design]\nplatform_joint_offset_deg = [40, 20]\n", "6: design.platform_joint_offset_deg: bounds are inverted"),
    ("[design]\nsearch_grid = [7.5, 9]\n", "6: design.search_grid: must be a whole number, got 7.5"),
])
def test_contradictory_settings_name_the_file_and_line(capsys, tmp_path, text, message):
    config = tmp_path / "site.toml"
    config.write_text("[station]\nlatitude_deg = 31.0\nlongitude_deg = -115.0\nheight_m = 2800.0\n" + text)
    out = tmp_path / "d.toml"
    code, _, err = run(capsys, "design", "--config", str(config), "--out", str(out))
    assert code == 2
    assert f"{config}:{message}" in err
    assert not out.exists()


def test_design_over_the_passes_of_a_day(capsys, tmp_path):
    out = tmp_path / "d.toml"
    code, stdout, err = run(capsys, "design", "--workspace", "passes", *START, "--days", "1", *QUICK, "--out", str(out),
                            "--json", "--accept-violations")
    doc = json.loads(stdout)
    assert code == 0
    assert doc["workspace"]["kind"] == "passes" and doc["workspace"]["passes"] >= 2
    assert "cone" not in doc["designed"] and doc["designed"]["passes"]["poses"] > 50
    passes = doc["designed"]["passes"]
    assert passes["max_speed_mm_s"] > 0.0 and passes["coverage"] == doc["configured"]["passes"]["coverage"]
    # the plan of the first pass, on the design, stays within what the design's proof saw over the day (the
    # approach into the window tilts a fraction of a degree beyond it, with the beam off: tracker.plan.motion)
    code, plan_out, _ = run(capsys, "plan", "--config", str(out), *START, "--rate", "10", "--out",
                            str(tmp_path / "p.mcap"), "--json")
    plan = json.loads(plan_out)
    assert plan["max_platform_joint_angle_deg"]["value"] <= passes["max_platform_joint_angle_deg"] + 0.5
    assert plan["max_base_joint_angle_deg"]["value"] <= passes["max_base_joint_angle_deg"] + 0.5
    # the fastest leg: tracking (what the proof saw), or the approach, which uses up to 90 % of the limit
    assert plan["max_leg_speed_mm_s"]["value"] <= max(1.1 * passes["max_speed_mm_s"], 90.0 + 0.5)


def test_the_shipped_example_meets_every_limit_and_the_budget():
    """config/designed-example.toml (made by the command in its first line; benchmarks/bench_design.py reruns it)."""
    from pathlib import Path

    from tracker.cli.config import load_config

    path = Path(__file__).resolve().parents[1] / "config" / "designed-example.toml"
    text = path.read_text()
    assert text.startswith("# Designed by tracker ")
    assert "tracker design --config paper --workspace both" in text.splitlines()[0]
    config = load_config(path)
    assert config.limits == load_config().limits and config.budget == load_config().budget
    assert config.station == load_config().station  # the mount was not searched
    alpha, beta = cone_grid(config.limits.beta_max_rad, 72, 17)
    check = validate_poses(config.hexapod, alpha, beta, with_geometry=True)
    assert not np.any(check.flags())  # no limit, and the actuators' budget, anywhere in the cone
    assert np.all(check.pointing_error_with_geometry_rad <= config.budget.orientation_rad)  # Table 1's errors too
    g = config.geometry
    header = text.splitlines()[2]
    assert f"R_B {g.base_radius_m:.4f} m, R_p {g.platform_radius_m:.4f} m" in header


def shipped_example_as_design_writes_it(path):
    """The text ``tracker design`` writes for the design in ``path``: its header, then the configuration as used
    (the design read back and written out: every table the settings have now, defaults included)."""
    from tracker.cli.config import load_config

    lines = path.read_text().splitlines(keepends=True)
    used = next(i for i, line in enumerate(lines) if line.startswith("# tracker configuration as used: "))
    body = load_config(path).to_toml().split("\n", 1)[1]  # its own "as used" line names the file read back
    return "".join(lines[:used + 1]) + body


def test_the_shipped_example_is_what_design_writes_today():
    """A settings table added since the file was made (``[calibration]``, ``[acquisition]``, ``[plan] encoding``)
    would be missing from it while ``tracker design`` writes it: benchmarks/bench_design.py's byte check fails.
    Rerun the command in its first line (it writes the same design: bench_design.py checks it)."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "config" / "designed-example.toml"
    assert path.read_text() == shipped_example_as_design_writes_it(path)
