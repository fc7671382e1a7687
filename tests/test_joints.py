"""Joint angles, leg-leg clearance and the base clearance against hand-built poses and brute force."""

from dataclasses import replace
import math

import numpy as np
import pytest

from tracker.hexapod.attitude import Convention, rotation_matrix
from tracker.hexapod.geometry import PlatformGeometry
from tracker.hexapod.joints import (
    PAIRS,
    JointAxis,
    cone_angles_rad,
    joint_spacing_m,
    joint_state,
    leg_distances_m,
    segment_distance_m,
)
from tracker.hexapod.limits import Limits, Violation, joint_flags
from tracker.hexapod.platform import Hexapod
from tracker.hexapod.validate import validate_poses


def brute_distance(p0, p1, q0, q1, steps=401):
    """The distance between two segments by a dense grid of both parameters, refined by Nelder-Mead."""
    from scipy.optimize import minimize

    s = np.linspace(0.0, 1.0, steps)
    a = p0 + s[:, None] * (p1 - p0)
    b = q0 + s[:, None] * (q1 - q0)
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    i, j = np.unravel_index(np.argmin(d), d.shape)

    def f(x):
        u, v = np.clip(x, 0.0, 1.0)
        return np.linalg.norm(p0 + u * (p1 - p0) - q0 - v * (q1 - q0))

    best = minimize(f, [s[i], s[j]], method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-15})
    return min(d[i, j], best.fun)


def test_segment_distance_against_brute_force(rng):
    p0, p1, q0, q1 = (rng.normal(size=(40, 3)) for _ in range(4))
    exact = segment_distance_m(p0, p1, q0, q1)
    brute = np.array([brute_distance(*(v[k] for v in (p0, p1, q0, q1))) for k in range(40)])
    assert exact == pytest.approx(brute, abs=1e-9)
    assert np.all(exact <= brute + 1e-12)  # the closed form is a true minimum


@pytest.mark.parametrize("p0, p1, q0, q1, expected", [
    ([0, 0, 0], [2, 0, 0], [1, -1, 0], [1, 1, 0], 0.0),  # crossing at (1, 0, 0)
    ([0, 0, 0], [2, 0, 0], [0, 1, 0], [2, 1, 0], 1.0),  # parallel, side by side
    ([0, 0, 0], [1, 0, 0], [3, 0, 0], [5, 0, 0], 2.0),  # collinear, apart: end to end
    ([0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 5, 0], math.sqrt(2.0)),  # nearest points at two ends
    ([0, 0, 0], [0, 0, 0], [1, -1, 3], [1, 1, 3], math.sqrt(10.0)),  # a point and a segment
    ([0, 0, 0], [1, 1, 1], [0, 0, 0], [1, 1, 1], 0.0),  # the same segment
])
def test_segment_distance_closed_cases(p0, p1, q0, q1, expected):
    got = float(segment_distance_m(*(np.array(v, dtype=float) for v in (p0, p1, q0, q1))))
    assert got == pytest.approx(expected, abs=1e-15)


def crossing_layout():
    """Base joints and platform joints (platform frame, platform at z = 1 m) whose legs 1 and 2 cross at (0, 0, 0.5)."""
    base = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, -2.0, 0.0], [2.0, 2.0, 0.0],
                     [-2.0, -2.0, 0.0]])
    platform = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, -2.0, 0.0], [2.0, 2.0, 0.0],
                         [-2.0, -2.0, 0.0]])
    return base, platform, np.array([0.0, 0.0, 1.0])


def test_two_crossing_legs_collide_and_only_they():
    base, platform, position = crossing_layout()
    state = joint_state(position[None], np.eye(3)[None], base, platform, position)
    pair = PAIRS.index((0, 1))
    assert state.pair_distance_m[0, pair] == pytest.approx(0.0, abs=1e-15)
    assert state.nearest_leg_m[0, :2] == pytest.approx([0.0, 0.0], abs=1e-15)
    assert np.all(state.nearest_leg_m[0, 2:] > 1.0)
    flags = joint_flags(state, Limits())
    assert [bool(f & Violation.COLLISION) for f in flags[0]] == [True, True, False, False, False, False]
    # a hair of separation, and no leg diameter, is no collision
    lifted = platform.copy()
    lifted[1, 1] = 1e-6
    state = joint_state(position[None], np.eye(3)[None], base, lifted, position)
    assert state.pair_distance_m[0, pair] == pytest.approx(0.5e-6, rel=1e-6)
    assert not np.any(joint_flags(state, replace(Limits(), leg_diameter_m=0.0)) & Violation.COLLISION)
    assert np.all(joint_flags(state, Limits())[0, :2] & Violation.COLLISION)


def test_coincident_joints_of_a_pair_collide():
    # phi_B = 0 puts the base joints of legs 6 and 1 at the same point: distance 0 at the base end
    g = PlatformGeometry(base_joint_offset_rad=0.0)
    state = joint_state(np.array([g.home_position_m]), np.eye(3)[None], g.base_joints_m(), g.platform_joints_m(),
                        g.home_position_m)
    assert state.pair_distance_m[0, PAIRS.index((0, 5))] == pytest.approx(0.0, abs=1e-15)
    assert float(joint_spacing_m(g.base_radius_m, 0.0)) == 0.0


def test_pair_distances_against_brute_force(rng):
    g = PlatformGeometry()
    alpha, beta = rng.uniform(0, 2 * np.pi, 3), rng.uniform(0, 0.7, 3)
    q = rotation_matrix(alpha, beta, Convention.TILT)
    r = np.array(g.home_position_m) + rng.normal(scale=0.05, size=(3, 3))
    top = r[:, None, :] + np.swapaxes(q @ g.platform_joints_m().T, 1, 2)
    exact = leg_distances_m(g.base_joints_m(), top)
    for n in range(3):
        brute = [brute_distance(g.base_joints_m()[i], top[n, i], g.base_joints_m()[j], top[n, j], 201)
                 for i, j in PAIRS]
        assert exact[n] == pytest.approx(brute, abs=1e-9)


def at_angle(angle_rad):
    """A pose whose leg 1 makes ``angle_rad`` with the base normal and with the platform normal: one leg on
    the base at (1, 0, 0), its platform joint at the platform centre, the platform level at height 1."""
    base = np.array([[1.0, 0.0, 0.0]] + [[0.0, 0.0, 0.0]] * 5)
    platform = np.zeros((6, 3))
    position = np.array([1.0 - math.tan(angle_rad), 0.0, 1.0])  # leg (-tan a, 0, 1)
    return base, platform, position


def test_a_joint_exactly_at_its_cone_limit_is_within_it():
    base, platform, position = at_angle(math.radians(45.0))
    state = joint_state(position[None], np.eye(3)[None], base, platform, position)
    angle = state.base_angle_rad[0, 0]
    assert angle == pytest.approx(math.pi / 4, abs=1e-15)
    assert state.platform_angle_rad[0, 0] == angle  # the platform is level: the same angle
    at_limit = replace(Limits(), base_joint_max_rad=float(angle), platform_joint_max_rad=float(angle),
                       leg_diameter_m=0.0, base_clearance_m=-1.0)
    assert joint_flags(state, at_limit)[0, 0] == 0
    just_below = replace(at_limit, base_joint_max_rad=float(angle) * (1 - 1e-12))
    assert joint_flags(state, just_below)[0, 0] == int(Violation.BASE_JOINT)
    just_below = replace(at_limit, platform_joint_max_rad=float(angle) * (1 - 1e-12))
    assert joint_flags(state, just_below)[0, 0] == int(Violation.PLATFORM_JOINT)


def test_platform_joint_angle_turns_with_the_platform():
    # a vertical leg under a platform tilted by beta makes beta with the platform's normal, 0 with the base's
    base = np.array([[0.0, 0.0, 0.0]] * 6)
    platform = np.zeros((6, 3))
    beta = np.array([0.0, 0.3, 0.6])
    q = rotation_matrix(np.zeros(3), beta, Convention.TILT)
    state = joint_state(np.array([[0.0, 0.0, 1.0]] * 3), q, base, platform, (0.0, 0.0, 1.0))
    assert state.base_angle_rad[:, 0] == pytest.approx([0.0] * 3, abs=1e-15)
    assert state.platform_angle_rad[:, 0] == pytest.approx(beta, abs=1e-15)


def test_home_axes_are_zero_at_home_and_normal_axes_match_the_leg_inclination():
    g = PlatformGeometry()
    r, q = np.array([g.home_position_m]), np.eye(3)[None]
    home = joint_state(r, q, g.base_joints_m(), g.platform_joints_m(), g.home_position_m, JointAxis.HOME,
                       JointAxis.HOME)
    assert home.base_angle_rad == pytest.approx(np.zeros((1, 6)), abs=1e-7)
    assert home.platform_angle_rad == pytest.approx(np.zeros((1, 6)), abs=1e-7)
    normal = joint_state(r, q, g.base_joints_m(), g.platform_joints_m(), g.home_position_m)
    legs = r[:, None, :] + g.platform_joints_m() - g.base_joints_m()
    inclination = np.arctan2(np.hypot(legs[..., 0], legs[..., 1]), legs[..., 2])
    assert normal.base_angle_rad == pytest.approx(inclination, abs=1e-15)
    assert cone_angles_rad(legs, [0.0, 0.0, -1.0]) == pytest.approx(math.pi - inclination, abs=1e-14)


def test_a_platform_joint_at_the_base_plane():
    # the platform at 0.5 m tilted by 30 deg about x: its joint at (0, -1, 0) comes down by sin 30 = 0.5
    base = np.array([[0.0, -1.5, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0], [-3.0, 0.0, 0.0], [2.0, 2.0, 0.0],
                     [-2.0, 2.0, 0.0]])
    platform = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.5, 0.5, 0.0],
                         [-0.5, 0.5, 0.0]])
    q = rotation_matrix(np.zeros(1), np.array([math.pi / 6]), Convention.TILT)
    state = joint_state(np.array([[0.0, 0.0, 0.5]]), q, base, platform, (0.0, 0.0, 0.5))
    assert state.platform_joint_height_m[0, 0] == pytest.approx(0.0, abs=1e-15)
    wide = replace(Limits(), leg_diameter_m=0.0, base_joint_max_rad=math.pi, platform_joint_max_rad=math.pi)
    height = float(state.platform_joint_height_m[0, 0])
    assert joint_flags(state, replace(wide, base_clearance_m=height))[0, 0] == 0
    assert joint_flags(state, replace(wide, base_clearance_m=height + 1e-12))[0, 0] == int(Violation.BASE_CLEARANCE)
    assert (joint_flags(state, replace(wide, base_clearance_m=0.1))[0].tolist()
            == [int(Violation.BASE_CLEARANCE)] + [0] * 5)


def test_validation_of_one_pose_equals_the_batch_and_margins_match_the_flags(rng):
    hexapod = Hexapod()
    alpha, beta = rng.uniform(0, 2 * np.pi, 7), rng.uniform(0, 0.7, 7)
    batch = validate_poses(hexapod, alpha, beta, with_geometry=True)
    for k in (0, 3, 6):
        one = validate_poses(hexapod, alpha[k], beta[k], with_geometry=True)
        assert one.leg_flags[0].tolist() == batch.leg_flags[k].tolist()
        assert one.pose_flags[0] == batch.pose_flags[k]
        for name, value in one.margins.items():
            assert value[0] == pytest.approx(batch.margins[name][k], rel=1e-12, abs=1e-15), name
    from tracker.hexapod.validate import MARGINS

    flags = batch.flags()
    for name, (_, _, flag) in MARGINS.items():
        assert np.array_equal(batch.margins[name] < 0, (flags & int(flag)) != 0), name
    assert np.all(batch.pointing_error_with_geometry_rad >= batch.pointing_error_rad)


def test_joint_limits_must_be_positive():
    from tracker.exceptions import SettingError

    with pytest.raises(SettingError, match="base_joint_max_deg: must be within"):
        Limits(base_joint_max_rad=0.0)
    with pytest.raises(SettingError, match="platform_joint_max_deg"):
        Limits(platform_joint_max_rad=-0.1)
