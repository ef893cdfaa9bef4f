"""Attitude for display, free of the Euler-angle artefact of vertical flight (pure numpy).

The yaw-pitch-roll sequence is singular at pitch +-90 deg, where a launch vehicle starts:
within a few degrees of vertical, yaw and roll are ill-conditioned (only their sum or
difference is defined) and a 0.007-deg attitude error shows as 0.1-1.7-deg yaw and roll
excursions (Falcon 9 at 23 s, pitch 85.9 deg). What is plotted instead:

* the **attitude error** from the error quaternion: ``e = -rotvec(q_ref^* q)``, body axes
  (roll, pitch, yaw), the rotation from the body to the reference
  (:func:`flexlv.core.rotations.attitude_error`, logged as ``*_true_error_deg``); defined
  at any attitude;
* the **attitude** as the reference angles (the guidance's own yaw, pitch and roll,
  numbers, not extracted from a rotation) minus that error, axis by axis: exact in the
  error's rotation-vector sense and never singular, so the plotted attitude minus its
  reference *is* the quaternion error.

The raw yaw-pitch-roll angles stay in ``timeseries.csv`` (``yaw_deg``, ``pitch_deg``,
``roll_deg``) for whoever needs that sequence.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

AXES = ("roll", "pitch", "yaw")

__all__ = ["AXES", "attitude_display", "quaternion_error_deg"]


def quaternion_error_deg(q_ref: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Attitude error ``-rotvec(q_ref^* q)`` [deg] in body axes, vectorised.

    Parameters
    ----------
    q_ref, q : numpy.ndarray
        Reference and actual attitude quaternions (body to inertial, scalar first),
        shape ``(n, 4)`` or ``(4,)``.

    Returns
    -------
    numpy.ndarray
        ``(n, 3)`` (roll, pitch, yaw) error [deg], the shortest rotation.
    """
    a = np.atleast_2d(np.asarray(q_ref, float))
    b = np.atleast_2d(np.asarray(q, float))
    w1, v1 = a[:, :1], -a[:, 1:]  # conjugate of q_ref
    w2, v2 = b[:, :1], b[:, 1:]
    w = w1 * w2 - np.sum(v1 * v2, axis=1, keepdims=True)
    v = w1 * v2 + w2 * v1 + np.cross(v1, v2)
    sign = np.where(w < 0.0, -1.0, 1.0)
    w, v = w * sign, v * sign
    n = np.linalg.norm(v, axis=1, keepdims=True)
    angle = 2.0 * np.arctan2(n, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        vec = np.where(n > 1e-12, v * angle / np.where(n > 0.0, n, 1.0), 2.0 * v)
    return -np.degrees(vec)


def attitude_display(df: pd.DataFrame) -> pd.DataFrame:
    """The attitude and its error as plotted (the module's docstring).

    Parameters
    ----------
    df : pandas.DataFrame
        :meth:`SimulationResult.to_pandas` output (``*_ref_deg``, ``*_true_error_deg``,
        and the flight computer's measured ``*_error_deg``).

    Returns
    -------
    pandas.DataFrame
        ``time_s`` and per axis ``{axis}_ref_deg``, ``{axis}_deg`` (reference minus the
        error), ``{axis}_error_deg`` (the true attitude error from the error quaternion)
        and ``{axis}_measured_error_deg`` (what the flight computer measured, bending at
        the sensor included).
    """
    out = {"time_s": df["time_s"].to_numpy()}
    for axis in AXES:
        ref = df[f"{axis}_ref_deg"].to_numpy()
        err = df[f"{axis}_true_error_deg"].to_numpy()
        out[f"{axis}_ref_deg"] = ref
        out[f"{axis}_deg"] = ref - err
        out[f"{axis}_error_deg"] = err
        out[f"{axis}_measured_error_deg"] = df[f"{axis}_error_deg"].to_numpy()
    return pd.DataFrame(out)
