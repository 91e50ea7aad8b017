"""highway-env's car physics in plain Python floats: the lateral controller, the kinematic bicycle model
and the collision test of two cars.

These are the formulas of highway-env 1.12 (``ControlledVehicle.steering_control`` for a straight lane
along x, ``Vehicle.step`` after ``clip_actions``, ``RoadObject._is_colliding`` with
``utils.are_polygons_intersecting``) in the same order of operations, on floats instead of numpy 0-d
values (numpy's ufunc call on a Python float costs ~1 us; highway-env makes dozens per frame).  The
controller (:class:`~narrow_road.scenario.controller.Controller`), the single env's cars
(:class:`~narrow_road.scenario.controller.NarrowVehicle`) and the scalar fast path
(:mod:`narrow_road.scenario.fast`) all use them.

Bit for bit with highway-env: ``math.cos`` / ``sin`` / ``sqrt`` give numpy's results (sqrt is exact;
cos and sin checked on millions of headings), but numpy's ``arcsin`` / ``tan`` / ``arctan`` can differ
from ``math``'s in the last bit (numpy uses its own SIMD code on AVX-512 machines, and a last-bit
difference grows to 1e-9 m within a few seconds where a car brakes to a stop while steering).  So those
three are numpy's unless the argument is below 1e-8, where both return the argument itself (a car
cruising on its lane's centre line steers by ~1e-16 rad: pure floats there).
``tests/test_scenario_fast.py`` checks the functions against highway-env's own on random states.
"""
from __future__ import annotations

import math

import numpy as np

# highway-env's constants (Vehicle, ControlledVehicle; checked against highway-env in the tests)
LENGTH, WIDTH = 5.0, 2.0
DIAGONAL = math.sqrt(LENGTH ** 2 + WIDTH ** 2)
MAX_SPEED, MIN_SPEED = 40.0, -40.0
TAU_HEADING, TAU_LATERAL = 0.2, 0.6
KP_HEADING, KP_LATERAL = 1 / TAU_HEADING, 1 / TAU_LATERAL
MAX_STEERING_ANGLE = math.pi / 3
_PI, _TWO_PI, _QUARTER = math.pi, 2 * math.pi, math.pi / 4
_cos, _sin, _sqrt = math.cos, math.sin, math.sqrt
_TINY = 1e-8          # below this asin(x) = tan(x) = atan(x) = x in float64, numpy and math alike
_SIN_QUARTER_UP = 0.7072    # above sin(pi/4) = 0.70711 with room: asin of it is past pi/4
_STEER_FULL = 0.6547        # above 0.65465 with room: atan(2 tan(asin c)) is past pi/3
_np_arcsin, _np_tan, _np_arctan = np.arcsin, np.tan, np.arctan


def _asin(x: float) -> float:
    return math.asin(x) if -_TINY < x < _TINY else float(np.arcsin(x))


def _tan(x: float) -> float:
    return math.tan(x) if -_TINY < x < _TINY else float(np.tan(x))


def _atan(x: float) -> float:
    return math.atan(x) if -_TINY < x < _TINY else float(np.arctan(x))


def steering(speed: float, heading: float, lateral: float, lane_heading: float) -> float:
    """``ControlledVehicle.steering_control`` towards a straight lane: ``lateral`` is the car's lateral
    coordinate in the lane's frame, ``lane_heading`` the lane's heading (0 eastbound, pi westbound)."""
    if lateral == 0.0 and heading == lane_heading and speed > 1e-2:
        return 0.0    # on the centre line, along it: every term below is a (signed) zero and the steer is 0.0
    if speed > 1e-2 or speed < -1e-2:                                           # utils.not_zero
        nz = speed
    else:
        nz = 1e-2 if speed >= 0 else -1e-2
    c = -KP_LATERAL * lateral / nz
    # asin(c) beyond +-pi/4 is clipped to +-pi/4: where c is clearly past sin(pi/4) = 0.70711 (asin(0.7072) -
    # pi/4 = 1e-4, far above any rounding) the clip's result is known without the asin
    if c > _SIN_QUARTER_UP:
        heading_ref = lane_heading + _QUARTER
    elif c < -_SIN_QUARTER_UP:
        heading_ref = lane_heading + -_QUARTER
    else:
        heading_cmd = c if -_TINY < c < _TINY else float(_np_arcsin(c))       # (asin of a tiny c is c)
        heading_ref = lane_heading + (_QUARTER if heading_cmd > _QUARTER else
                                      (-_QUARTER if heading_cmd < -_QUARTER else heading_cmd))
    c = LENGTH / 2 / nz * (KP_HEADING * (((heading_ref - heading) + _PI) % _TWO_PI - _PI))   # utils.wrap_to_pi
    # the steer atan(2 tan(asin c)) is clipped to +-pi/3 where |c| > 0.65465 (2 tan(asin c) = tan(pi/3)):
    # past 0.6547 (5e-5 rad beyond the clip) the result is the clip's
    if c > _STEER_FULL:
        return MAX_STEERING_ANGLE
    if c < -_STEER_FULL:
        return -MAX_STEERING_ANGLE
    if -_TINY < c < _TINY:            # asin and tan of a tiny angle: the angle
        z = 2 * c
        steer = z if -_TINY < z < _TINY else float(_np_arctan(z))
    else:                             # (2 tan(asin c) >= 2 |c| is not tiny: numpy's arctan, as _atan)
        # (each numpy result as a float before the next call: the same values, numpy's call on a float is faster)
        steer = float(_np_arctan(2.0 * float(_np_tan(float(_np_arcsin(c))))))
    return MAX_STEERING_ANGLE if steer > MAX_STEERING_ANGLE else (
        -MAX_STEERING_ANGLE if steer < -MAX_STEERING_ANGLE else steer)


def clip_acceleration(speed: float, acc: float) -> float:
    """``Vehicle.clip_actions``' speed limits (a car that is not crashed)."""
    if speed > MAX_SPEED:
        return min(acc, 1.0 * (MAX_SPEED - speed))
    if speed < MIN_SPEED:
        return max(acc, 1.0 * (MIN_SPEED - speed))
    return acc


def bicycle(x: float, y: float, heading: float, speed: float, acc: float, steer: float, dt: float):
    """One ``Vehicle.step`` of the kinematic bicycle model (actions already clipped, no impact):
    (x, y, heading, speed)."""
    beta = _atan(1 / 2 * _tan(steer))
    hb = heading + beta
    return (x + speed * _cos(hb) * dt, y + speed * _sin(hb) * dt,
            heading + speed * _sin(beta) / (LENGTH / 2) * dt, speed + acc * dt)


def collide(xa: float, ya: float, ha: float, va: float, xb: float, yb: float, hb: float, vb: float, dt: float):
    """``a.handle_collisions(b, dt)`` of two cars: (intersecting, will_intersect, (tx, ty)) - the impact
    transition of ``a`` is ``t / 2``, of ``b`` ``-t / 2`` when ``will_intersect``.  (The separating-axis
    test of ``utils.are_polygons_intersecting`` over the 8 edge normals, unrolled: the same products, sums
    and comparisons in the same order, so the same floats.)"""
    dx, dy = xb - xa, yb - ya
    if _sqrt(dx * dx + dy * dy) > (DIAGONAL + DIAGONAL) / 2 + va * dt:
        return False, False, None
    hl, hw = LENGTH / 2, WIDTH / 2
    c, s = _cos(ha), _sin(ha)
    a0x, a0y = c * -hl + -s * -hw + xa, s * -hl + c * -hw + ya           # the corners (highway-env's polygon)
    a1x, a1y = c * -hl + -s * hw + xa, s * -hl + c * hw + ya
    a2x, a2y = c * hl + -s * hw + xa, s * hl + c * hw + ya
    a3x, a3y = c * hl + -s * -hw + xa, s * hl + c * -hw + ya
    ca, sa = c, s
    c, s = _cos(hb), _sin(hb)
    b0x, b0y = c * -hl + -s * -hw + xb, s * -hl + c * -hw + yb
    b1x, b1y = c * -hl + -s * hw + xb, s * -hl + c * hw + yb
    b2x, b2y = c * hl + -s * hw + xb, s * hl + c * hw + yb
    b3x, b3y = c * hl + -s * -hw + xb, s * hl + c * -hw + yb
    rx = va * ca * dt - vb * c * dt
    ry = va * sa * dt - vb * s * dt
    intersecting = will = True
    min_distance, axis = math.inf, None
    for p1x, p1y, p2x, p2y in ((a0x, a0y, a1x, a1y), (a1x, a1y, a2x, a2y), (a2x, a2y, a3x, a3y),
                               (a3x, a3y, a0x, a0y), (b0x, b0y, b1x, b1y), (b1x, b1y, b2x, b2y),
                               (b2x, b2y, b3x, b3y), (b3x, b3y, b0x, b0y)):
        n0, n1 = -p2y + p1y, p2x - p1x
        norm = _sqrt(n0 * n0 + n1 * n1)
        n0, n1 = n0 / norm, n1 / norm
        # min / max of the corners' projections (the first extreme, as min() / max() of the list)
        min_a = max_a = a0x * n0 + a0y * n1
        q = a1x * n0 + a1y * n1
        if q < min_a:
            min_a = q
        if q > max_a:
            max_a = q
        q = a2x * n0 + a2y * n1
        if q < min_a:
            min_a = q
        if q > max_a:
            max_a = q
        q = a3x * n0 + a3y * n1
        if q < min_a:
            min_a = q
        if q > max_a:
            max_a = q
        min_b = max_b = b0x * n0 + b0y * n1
        q = b1x * n0 + b1y * n1
        if q < min_b:
            min_b = q
        if q > max_b:
            max_b = q
        q = b2x * n0 + b2y * n1
        if q < min_b:
            min_b = q
        if q > max_b:
            max_b = q
        q = b3x * n0 + b3y * n1
        if q < min_b:
            min_b = q
        if q > max_b:
            max_b = q
        if (min_b - max_a if min_a < min_b else min_a - max_b) > 0:
            intersecting = False
        vp = n0 * rx + n1 * ry
        if vp < 0:
            min_a += vp
        else:
            max_a += vp
        dist = min_b - max_a if min_a < min_b else min_a - max_b
        if dist > 0:
            will = False
        if not intersecting and not will:
            return False, False, None
        if abs(dist) < min_distance:
            min_distance = abs(dist)
            cdx = (a0x + a1x + a2x + a3x) / 4 - (b0x + b1x + b2x + b3x) / 4
            cdy = (a0y + a1y + a2y + a3y) / 4 - (b0y + b1y + b2y + b3y) / 4
            axis = (n0, n1) if cdx * n0 + cdy * n1 > 0 else (-n0, -n1)
    return intersecting, will, ((min_distance * axis[0], min_distance * axis[1]) if will else None)


__all__ = ["steering", "bicycle", "clip_acceleration", "collide", "LENGTH", "WIDTH", "DIAGONAL",
           "MAX_STEERING_ANGLE"]
