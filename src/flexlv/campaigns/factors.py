"""The factors of one run: what a dispersion expands to, their draw from the run's stream
``default_rng(SeedSequence([seed, index]))`` (the corners of the box first) and their
application to the nominal vehicle record (a NamedTuple ``_replace``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flexlv.model.structure import mode_labels
from flexlv.units import DEG

if TYPE_CHECKING:
    pass
from flexlv.campaigns.spec import DISPERSIONS, CampaignSpec, Dispersion


@dataclass(frozen=True)
class Factor:
    """One drawn factor of a run: which dispersion, on which component, under which column.

    Attributes
    ----------
    dispersion : str
        A key of :data:`DISPERSIONS`.
    component : int
        Bending mode number (1, 2, ... for ``mode_*``), gimbal axis index (``2 i`` mu,
        ``2 i + 1`` eta of engine i, for the misalignment), body axis (0 p, 1 q, 2 r, for
        the gyro bias); 0 for a dispersion with one component.
    column : str
        Its column in ``runs.csv`` (unit in the name).
    """

    dispersion: str
    component: int
    column: str


def dispersion_factors(d: Dispersion, n_modes_per_plane: int, n_engines: int
                       ) -> list[Factor]:
    """The factors a dispersion expands to, in draw order.

    Parameters
    ----------
    d : Dispersion
        The dispersion to expand.
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    if d.name == "mode_frequencies":
        return [Factor(d.name, k + 1, f"mode{k + 1}_frequency_rel")
                for k in range(n_modes_per_plane)]
    if d.name == "mode_shapes":
        return [Factor(d.name, k + 1, f"mode{k + 1}_shape_rel")
                for k in range(n_modes_per_plane)]
    if d.name == "engine_misalignment_deg":
        return [Factor(d.name, 2 * i + j, f"misalign_{a}{i}_deg")
                for i in range(n_engines) for j, a in enumerate(("mu", "eta"))]
    if d.name == "gyro_bias_deg_s":
        return [Factor(d.name, j, f"gyro_bias_{a}_deg_s") for j, a in enumerate("pqr")]
    if d.name == "engine_out":
        return [Factor(d.name, 0, "engine_out_engine"), Factor(d.name, 1, "engine_out_t_s")]
    column = d.name if DISPERSIONS[d.name][0] == "offset" else f"{d.name}_rel"
    return [Factor(d.name, 0, column)]


def factor_columns(spec: CampaignSpec, n_modes_per_plane: int, n_engines: int) -> list[str]:
    """All factor columns of a campaign, in draw order.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    return [f.column for d in spec.dispersions
            for f in dispersion_factors(d, n_modes_per_plane, n_engines)]


def corner_factors(spec: CampaignSpec, n_modes_per_plane: int, n_engines: int
                   ) -> list[Factor]:
    """The factors whose corners (+-half_width) are the campaign's first ``2^m`` runs.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    return list(_corners(spec.dispersions, n_modes_per_plane, n_engines))


def _corners(dispersions: tuple[Dispersion, ...], n_modes_per_plane: int, n_engines: int
             ) -> tuple[Factor, ...]:
    """:func:`corner_factors` of these dispersions (the one definition :func:`draw_plan`
    shares)."""
    return tuple(f for d in dispersions if d.distribution == "uniform" and d.corners
                 for f in dispersion_factors(d, n_modes_per_plane, n_engines))


def draw_factors(spec: CampaignSpec, index: int, n_modes_per_plane: int, n_engines: int
                 ) -> tuple[int, dict[Factor, float]]:
    """Per-run seed and factor values of run ``index`` (pure in ``(spec, index)``).

    Factors are drawn in the order of ``spec.dispersions`` and of their components from
    ``default_rng(SeedSequence([seed, index]))``; the corners of the "uniform, corners"
    factors come first: for ``index < 2^m`` (m such factors) bit j of ``index`` picks the
    sign of factor j.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    index : int
        Run index within the campaign (0-based).
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    ss = np.random.SeedSequence([int(spec.seed), int(index)])
    run_seed = int(ss.generate_state(1, dtype=np.uint32)[0])
    rng = np.random.default_rng(ss)
    plan, n_corner = draw_plan(spec.dispersions, n_modes_per_plane, n_engines)
    is_corner = index < 2 ** n_corner if n_corner else False
    out: dict[Factor, float] = {}
    for d, factors in plan:
        for f, bit in factors:
            if f.column == "engine_out_engine":  # the failing engine: uniform over all
                out[f] = float(rng.integers(n_engines))
                continue
            if d.distribution == "uniform":
                u = float(rng.uniform(-d.half_width, d.half_width))  # always drawn: stable streams
                if is_corner and d.corners:
                    u = d.half_width if (index >> bit) & 1 else -d.half_width
            elif d.distribution == "normal":
                u = float(rng.normal(d.mean, d.sigma))
            else:
                u = float(d.values[index % len(d.values)])
            out[f] = abs(u) if f.column == "engine_out_t_s" else u
    return run_seed, out


@functools.lru_cache(maxsize=32)
def draw_plan(dispersions: tuple[Dispersion, ...], n_modes_per_plane: int, n_engines: int
              ) -> tuple[tuple[tuple[Dispersion, tuple[tuple[Factor, int], ...]], ...], int]:
    """The factors :func:`draw_factors` draws, in draw order, expanded once per campaign
    (not for every run): per dispersion its factors, each with the bit of the run index
    that picks its corner (its place among :func:`corner_factors`; -1 for none), and the
    number of corner factors.

    Parameters
    ----------
    dispersions : tuple of Dispersion
        The campaign's dispersions (``CampaignSpec.dispersions``).
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    corner = _corners(dispersions, n_modes_per_plane, n_engines)
    plan = tuple(
        (d, tuple((f, corner.index(f) if d.distribution == "uniform" and d.corners else -1)
                  for f in dispersion_factors(d, n_modes_per_plane, n_engines)))
        for d in dispersions)
    return plan, len(corner)


def mode_numbers(planes: tuple[str, ...]) -> np.ndarray:
    """Bending mode number of each mode of a canonical :class:`ModeSet` order (from its
    labels: "y2" is mode 2), so a dispersion of mode k moves mode k in both planes.

    Parameters
    ----------
    planes : tuple of str
        Plane ("y" or "z") of each bending mode, in the canonical mode order.
    """
    # from the labels directly (as flexlv.campaigns.linear_robustness.mode_numbers_from_planes):
    # flexlv.linear pulls in python-control, 0.7 s of each campaign worker's start
    return np.array([int(label[1:]) for label in mode_labels(tuple(planes))], int)


def apply_factors(p, factors: dict[Factor, float], numbers: np.ndarray | None = None):
    """A copy of the vehicle record ``p`` (VehicleParams) with the factors applied.

    Parameters
    ----------
    p : VehicleParams
        Nominal record.
    factors : dict of Factor -> float
        From :func:`draw_factors` (relative for "scale" dispersions, the name's unit for
        "offset" ones).
    numbers : ndarray of int, optional
        Bending mode number of each mode of ``p`` (:func:`mode_numbers` of the vehicle's
        mode planes); a mode-k factor acts on every mode numbered k, in both planes.
    """
    rep = {}
    nf = p.n_modes
    numbers = np.arange(1, nf + 1) if numbers is None else np.asarray(numbers)
    f_scale = np.ones(nf)
    s_scale = np.ones(nf)
    zeta = 1.0
    cn = ca = inertia = thrust = wind_speed = 1.0
    xcp = cg = wind_dir = 0.0
    off = np.zeros(2 * p.engine_lambda.shape[0])
    bias = np.zeros(3)
    act = {"actuator_frequency": 1.0, "actuator_damping": 1.0, "actuator_rate_limit": 1.0}
    for f, value in factors.items():
        name = f.dispersion
        if name == "mode_frequencies":
            f_scale[numbers == f.component] += value
        elif name == "mode_shapes":
            s_scale[numbers == f.component] += value
        elif name == "mode_damping":
            zeta += value
        elif name == "normal_force":
            cn += value
        elif name == "axial_force":
            ca += value
        elif name == "center_of_pressure_m":
            xcp += value
        elif name == "cg_m":
            cg += value
        elif name == "inertia":
            inertia += value
        elif name == "thrust":
            thrust += value
        elif name == "wind_speed":
            wind_speed += value
        elif name == "wind_direction_deg":
            wind_dir += value
        elif name == "engine_misalignment_deg":
            off[f.component] = value * DEG
        elif name == "gyro_bias_deg_s":
            bias[f.component] = value * DEG
        elif name in act:
            act[name] += value
    if nf:
        rep["mode_omega"] = p.mode_omega * f_scale[None, :]
        for name in ("phi_nozzle", "sigma_nozzle", "phi_sensor", "sigma_sensor"):
            rep[name] = getattr(p, name) * s_scale[None, :, None]
        rep["mode_zeta"] = p.mode_zeta * zeta
    present = {f.dispersion for f in factors}
    if "normal_force" in present:
        rep["aero_cn"] = p.aero_cn * cn
    if "axial_force" in present:
        rep["aero_ca"] = p.aero_ca * ca
    if "center_of_pressure_m" in present:
        rep["aero_xcp"] = p.aero_xcp + xcp
    if "cg_m" in present:
        rep["xcg_nodes"] = p.xcg_nodes + cg
    if "inertia" in present:
        rep["inertia_nodes"] = p.inertia_nodes * inertia
    if "thrust" in present:
        rep["thrust_vac"] = p.thrust_vac * thrust
        rep["exit_area"] = p.exit_area * thrust
    wind = p.wind_ned.copy()
    if "wind_speed" in present:
        wind = wind * wind_speed
    if "wind_direction_deg" in present:
        a = wind_dir * DEG
        c, s = np.cos(a), np.sin(a)
        wind = np.column_stack([c * wind[:, 0] - s * wind[:, 1],
                                s * wind[:, 0] + c * wind[:, 1], wind[:, 2]])
    rep["wind_ned"] = np.ascontiguousarray(wind)
    rep["gimbal_offset"] = off
    rep["gyro_bias"] = bias
    if "actuator_frequency" in present:
        rep["act_wn"] = p.act_wn * act["actuator_frequency"]
    if "actuator_damping" in present:
        rep["act_zeta"] = p.act_zeta * act["actuator_damping"]
    if "actuator_rate_limit" in present:
        rep["act_rate_limit"] = p.act_rate_limit * act["actuator_rate_limit"]
    rep.update(_coupling_factors(p, factors))
    return p._replace(**rep)


def _coupling_factors(p, factors: dict[Factor, float]) -> dict:
    """The record fields of the slosh and tail-wags-dog dispersions: the frequency scales
    ``kappa`` by ``(1 + d)^2`` (``omega^2 = a kappa``), mass, damping and engine inertia
    scale by ``1 + d``."""
    scale = {"slosh_frequency": 1.0, "slosh_mass": 1.0, "slosh_damping": 1.0,
             "engine_inertia": 1.0}
    for f, value in factors.items():
        if f.dispersion in scale:
            scale[f.dispersion] += value
    present = {f.dispersion for f in factors}
    rep = {}
    if "slosh_frequency" in present:
        rep["slosh_kappa"] = p.slosh_kappa * scale["slosh_frequency"] ** 2
    if "slosh_mass" in present:
        rep["slosh_mass"] = p.slosh_mass * scale["slosh_mass"]
    if "slosh_damping" in present:
        rep["slosh_zeta"] = p.slosh_zeta * scale["slosh_damping"]
    if "engine_inertia" in present:
        rep["engine_inertia"] = p.engine_inertia * scale["engine_inertia"]
    return rep


