"""Quaternions, rotation matrices and Euler angles (compiled).

Conventions (see ``docs/theory.md``):

* Quaternions are scalar-first ``[q0, q1, q2, q3]`` (Hamilton product).
* The attitude quaternion ``q`` rotates body-frame vectors into the inertial frame:
  ``v_I = C(q) v_B``; the paper's :math:`R_\\mathcal{I}^{\\mathcal{B}_r}` is ``C(q).T``.
* ``R_e(theta)`` is the active rotation by ``theta`` about the unit vector ``e``.
* Euler angles are yaw-pitch-roll (Z-Y-X): ``C = Rz(psi) Ry(theta) Rx(phi)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def quat_product(a, b) -> tuple[float, float, float, float]:
    """Hamilton product ``a * b`` of two scalar-first quaternions (arrays or 4-tuples), as
    a 4-tuple (no array: the flight loop allocates nothing)."""
    return (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])


@njit(cache=True, inline="always")
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of two scalar-first quaternions (:func:`quat_product`)."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = quat_product(a, b)
    return out


@njit(cache=True, inline="always")
def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion)."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


@njit(cache=True, inline="always")
def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion along ``q``."""
    return q / np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)


@njit(cache=True, inline="always")
def dcm_tuple(q0: float, q1: float, q2: float, q3: float) -> tuple:
    """Rotation matrix ``C`` (``v_I = C v_B``) of the quaternion ``(q0, q1, q2, q3)`` as a
    row-major 9-tuple (no allocation)."""
    return (q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2.0 * (q1 * q2 - q0 * q3),
            2.0 * (q1 * q3 + q0 * q2),
            2.0 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
            2.0 * (q2 * q3 - q0 * q1),
            2.0 * (q1 * q3 - q0 * q2), 2.0 * (q2 * q3 + q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)


@njit(cache=True, inline="always")
def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``C`` with ``v_I = C v_B`` for the attitude quaternion ``q``."""
    c = dcm_tuple(q[0], q[1], q[2], q[3])
    C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            C[i, j] = c[3 * i + j]
    return C


@njit(cache=True, inline="always")
def quat_from_euler_zyx_t(psi: float, theta: float, phi: float
                          ) -> tuple[float, float, float, float]:
    """Attitude quaternion of yaw ``psi``, pitch ``theta``, roll ``phi`` [rad] (Z-Y-X), as
    a 4-tuple."""
    cy, sy = np.cos(0.5 * psi), np.sin(0.5 * psi)
    cp, sp = np.cos(0.5 * theta), np.sin(0.5 * theta)
    cr, sr = np.cos(0.5 * phi), np.sin(0.5 * phi)
    return (cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr)


@njit(cache=True, inline="always")
def quat_from_euler_zyx(psi: float, theta: float, phi: float) -> np.ndarray:
    """Attitude quaternion of yaw ``psi``, pitch ``theta``, roll ``phi`` [rad] (Z-Y-X)."""
    q = quat_from_euler_zyx_t(psi, theta, phi)
    return np.array([q[0], q[1], q[2], q[3]])


@njit(cache=True, inline="always")
def euler_zyx_from_quat(q: np.ndarray) -> np.ndarray:
    """Yaw, pitch, roll [rad] of the attitude quaternion ``q`` (display only).

    At the gimbal lock (pitch +/-90 deg, i.e. vertical flight) only ``psi - phi`` (or
    ``psi + phi``) is defined; the roll is then reported as zero and the whole angle is
    given to the yaw. Control never uses these angles: it works on quaternion errors.
    """
    C = quat_to_dcm(q)
    s = -C[2, 0]
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    theta = np.arcsin(s)
    if np.sqrt(C[0, 0] ** 2 + C[1, 0] ** 2) < 1e-9:
        phi = 0.0
        psi = np.arctan2(-C[0, 1], C[1, 1])
    else:
        psi = np.arctan2(C[1, 0], C[0, 0])
        phi = np.arctan2(C[2, 1], C[2, 2])
    return np.array([psi, theta, phi])


@njit(cache=True, inline="always")
def euler_zyx_display(q: np.ndarray, roll_hint: float, lock_cos: float) -> np.ndarray:
    """Yaw, pitch, roll [rad] for display, regularised near the gimbal lock.

    Within ``cos(pitch) < lock_cos`` of vertical, yaw and roll are ill-conditioned (only
    ``psi -/+ phi`` is defined), so the roll is set to ``roll_hint`` (the reference roll)
    and the yaw follows from the defined combination. Elsewhere equal to
    :func:`euler_zyx_from_quat`.
    """
    e = euler_zyx_from_quat(q)
    if np.cos(e[1]) >= lock_cos:
        return e
    C = quat_to_dcm(q)
    combo = np.arctan2(-C[0, 1], C[1, 1])  # psi - phi (pitch +90) or psi + phi (pitch -90)
    psi = combo + roll_hint if e[1] > 0.0 else combo - roll_hint
    psi = np.arctan2(np.sin(psi), np.cos(psi))
    return np.array([psi, e[1], roll_hint])


@njit(cache=True, inline="always")
def rotation_vector_t(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Rotation vector [rad] (axis times angle, angle in [0, pi]) of the unit quaternion
    ``(w, x, y, z)``, as a 3-tuple."""
    if w < 0.0:  # shortest rotation
        w, x, y, z = -w, -x, -y, -z
    n = np.sqrt(x ** 2 + y ** 2 + z ** 2)
    if n < 1e-12:
        return 2.0 * x, 2.0 * y, 2.0 * z
    f = 2.0 * np.arctan2(n, w) / n
    return x * f, y * f, z * f


@njit(cache=True, inline="always")
def rotation_vector_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] (axis times angle, angle in [0, pi]) of the unit quaternion ``q``
    (:func:`rotation_vector_t`)."""
    r = rotation_vector_t(q[0], q[1], q[2], q[3])
    return np.array([r[0], r[1], r[2]])


@njit(cache=True, inline="always")
def attitude_error_t(q_ref, q) -> tuple[float, float, float]:
    """:func:`attitude_error` of two quaternions (arrays or 4-tuples), as a 3-tuple."""
    d = quat_product((q_ref[0], -q_ref[1], -q_ref[2], -q_ref[3]), q)
    r = rotation_vector_t(d[0], d[1], d[2], d[3])
    return -r[0], -r[1], -r[2]


@njit(cache=True, inline="always")
def attitude_error(q_ref: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Attitude error ``reference - actual`` [rad] in body axes (roll, pitch, yaw).

    It is minus the rotation vector of ``q_ref^* q`` (the rotation from the reference to
    the body frame), so for small errors about a single axis it equals the difference of
    the reference and actual angle about that axis, and it stays defined in vertical flight.
    """
    e = attitude_error_t(q_ref, q)
    return np.array([e[0], e[1], e[2]])


@njit(cache=True, inline="always")
def rot_x(angle: float) -> np.ndarray:
    """Active rotation matrix ``R_e1(angle)``."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@njit(cache=True, inline="always")
def rot_y(angle: float) -> np.ndarray:
    """Active rotation matrix ``R_e2(angle)``."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@njit(cache=True, inline="always")
def rot_z(angle: float) -> np.ndarray:
    """Active rotation matrix ``R_e3(angle)``."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
