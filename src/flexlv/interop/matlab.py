"""Linear models along the trajectory as a MATLAB file and as named python-control systems.

``linear_models.mat`` (written by :func:`write_linear_models_mat`, read by MATLAB's
``load`` or :func:`scipy.io.loadmat`) holds::

    t_s, mach, qbar_pa          1 x N   operating points along the nominal flight
    pitch, yaw, roll            struct  one per channel, with
        A  n x n x N,  B  n x m x N,  C  p x n x N,  D  p x m x N   (SI: rad, m, s)
        E  n x m x N                  only with tail-wags-dog: x' = A x + B u + E u''
                                      (the engines' inertia reacting the gimbal's
                                      angular acceleration)
        states, inputs, outputs       cell arrays of the signal names (unit in the name)
        includes                      cell array: what the model carries (rigid body,
                                      bending modes, slosh, tail-wags-dog, ...)
    pitch_actuated, yaw_actuated      with the vehicle's TVC servo (when written with the
        A, B, C, D, states, ...       loop elements): the plant ``analyze`` closes, input
                                      the gimbal command, the tail-wags-dog term folded in
    units, description          char

so that in MATLAB ``sys = ss(pitch.A(:,:,k), pitch.B(:,:,k), pitch.C(:,:,k),
pitch.D(:,:,k), 'StateName', pitch.states, 'InputName', pitch.inputs, 'OutputName',
pitch.outputs)`` is the pitch channel at ``t_s(k)``; with tail-wags-dog on, that system
leaves out ``E u''``: close the loop on ``pitch_actuated`` (a proper system with it).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flexlv.control.loops import actuated_plant
from flexlv.linear.linearize import LinearModel
from flexlv.validation import checked_arguments

if TYPE_CHECKING:
    from flexlv.control.loops import LoopElements
    from flexlv.linear.linearize import TrajectoryLinearization

__all__ = ["actuated_channel", "channel_systems", "linear_models_mat_dict", "model_contents",
           "write_linear_models_mat"]

CHANNELS = ("pitch", "yaw", "roll")


def _cell(names) -> np.ndarray:
    """A MATLAB cell array (column) of strings."""
    out = np.empty((len(names), 1), dtype=object)
    for i, n in enumerate(names):
        out[i, 0] = str(n)
    return out


def _stack(models, attr: str) -> np.ndarray:
    """``models[k].attr`` stacked along a third axis (MATLAB's page index)."""
    return np.stack([np.asarray(getattr(m, attr), float) for m in models], axis=2)


def model_contents(model) -> list[str]:
    """What a channel model carries, from its signals: the rigid body, the bending modes,
    slosh, the tail-wags-dog term.

    Parameters
    ----------
    model : LinearModel
        A channel model.
    """
    out = ["rigid body (attitude, rate" + (", normal velocity)" if any(
        s.startswith(("w_", "v_")) for s in model.states) else ")")]
    modes = [s for s in model.states if s.startswith("xi") and "_" not in s]
    if modes:
        out.append(f"bending modes ({', '.join(modes)})")
    slosh = [s for s in model.states if s.startswith("slosh") and "rate" not in s]
    if slosh:
        out.append(f"slosh ({len(slosh)} tank modes)")
    if getattr(model, "E", None) is not None:
        out.append("tail-wags-dog (E: the gimbal's angular acceleration)")
    return out


def actuated_channel(model, elements):
    """The channel with the vehicle's TVC servo in front (input: the gimbal command
    [rad]), the tail-wags-dog term folded in: the plant :func:`flexlv.control.loop_analysis.analyze`
    closes (:func:`flexlv.control.loops.actuated_plant`), as a LinearModel.

    Parameters
    ----------
    model : LinearModel
        A channel model.
    elements : LoopElements
        The loop's elements (:func:`flexlv.control.loops.flight_loop_elements`).
    """
    A, B, C = actuated_plant(model, elements)
    extra = ("gimbal_rad", "gimbal_rate_rad_s") if A.shape[0] > model.A.shape[0] else ()
    return LinearModel(t=model.t, A=A, B=B, C=C, D=np.zeros((C.shape[0], 1)),
                       states=(*model.states, *extra), inputs=("gimbal_command_rad",),
                       outputs=model.outputs)


def channel_signals(lin) -> dict:
    """Each channel's states, inputs, outputs and what its models carry
    (:func:`model_contents`): ``linear_models.json`` ``channels``, the same models the
    ``.mat`` export and the loop analysis use.

    Parameters
    ----------
    lin : TrajectoryLinearization
        The models along the flight.
    """
    out = {}
    for channel in CHANNELS:
        m = getattr(lin, channel)[0]
        out[channel] = {"states": list(m.states), "inputs": list(m.inputs),
                        "outputs": list(m.outputs), "includes": model_contents(m)}
    return out


def _channel_record(models, includes: list[str]) -> dict:
    first = models[0]
    for m in models[1:]:
        if (m.states, m.inputs, m.outputs) != (first.states, first.inputs, first.outputs):
            raise ValueError("channel models change their signals along the flight")
    rec = {"A": _stack(models, "A"), "B": _stack(models, "B"),
           "C": _stack(models, "C"), "D": _stack(models, "D"),
           "states": _cell(first.states), "inputs": _cell(first.inputs),
           "outputs": _cell(first.outputs), "includes": _cell(includes)}
    if getattr(first, "E", None) is not None:
        rec["E"] = _stack(models, "E")
    return rec


def linear_models_mat_dict(lin, elements=None) -> dict:
    """The content of ``linear_models.mat`` (see the module docstring).

    Parameters
    ----------
    lin : TrajectoryLinearization
        Result of :func:`flexlv.linear.linearize.linearize_trajectory`.
    elements : LoopElements, optional
        The loop's elements: with them the pitch and yaw channels are also written with
        the TVC servo in front (``pitch_actuated``, ``yaw_actuated``).

    Returns
    -------
    dict
        Ready for :func:`scipy.io.savemat`.
    """
    out: dict = {"t_s": np.asarray(lin.times, float)[None, :],
                 "mach": np.asarray(lin.mach, float)[None, :],
                 "qbar_pa": np.asarray(lin.qbar, float)[None, :],
                 "units": "SI: states, inputs and outputs in rad, m, s as their names say",
                 "description": "flexlv frozen-time channel models along the nominal flight: "
                                "x' = A x + B u, y = C x + D u at each t_s(k) (page k)"}
    for channel in CHANNELS:
        models = getattr(lin, channel)
        out[channel] = _channel_record(models, model_contents(models[0]))
        if elements is not None and channel != "roll":
            act = [actuated_channel(m, elements) for m in models]
            out[f"{channel}_actuated"] = _channel_record(
                act, [*model_contents(models[0]), "TVC servo (second order, the vehicle's "
                      "natural frequency and damping)"])
    return out


@checked_arguments
def write_linear_models_mat(lin: TrajectoryLinearization, path: str | os.PathLike,
                            elements: LoopElements | None = None) -> Path:
    """Write ``linear_models.mat`` (MATLAB 5 format, compressed); returns its path.

    Parameters
    ----------
    lin : TrajectoryLinearization
        Result of :func:`flexlv.linear.linearize.linearize_trajectory`.
    path : str or os.PathLike
        Path of the ``.mat`` file written.
    elements : LoopElements, optional
        The loop's elements: the servo-actuated channels are written too.
    """
    from scipy.io import savemat

    out = Path(path)
    savemat(out, linear_models_mat_dict(lin, elements), do_compression=True, oned_as="row")
    return out


def channel_systems(lin, channel: str = "pitch", elements=None) -> list:
    """One named ``control.StateSpace`` per linearisation time of a channel.

    Parameters
    ----------
    lin : TrajectoryLinearization
    channel : {"pitch", "yaw", "roll"}
    elements : LoopElements, optional
        With them, the channel with the TVC servo in front (tail-wags-dog folded in);
        required when the models carry the tail-wags-dog term.

    Returns
    -------
    list of control.StateSpace
        Named ``"<channel>_t<time>s"`` with the model's state, input and output names.
    """
    if channel not in CHANNELS:
        raise ValueError(f"channel must be one of {', '.join(CHANNELS)}, got {channel!r}")
    models = getattr(lin, channel)
    if elements is not None:
        models = [actuated_channel(m, elements) for m in models]
    elif getattr(models[0], "E", None) is not None:
        raise ValueError(f"the {channel} models carry the tail-wags-dog term (E u''), which "
                         "a state space without the servo cannot: pass elements= to get "
                         "the servo-actuated plant that analyze closes")
    return [m.to_control(name=f"{channel}_t{m.t:g}s") for m in models]
