"""The paper's whole study in one call: :func:`reproduce_study`.

Vehicle data, modal analysis, nominal trajectory, linear models and the design point, loop
analysis of both filters (and of none), the nominal nonlinear flights with wind for both
filters and the unfiltered one, and the Monte-Carlo robustness of both filters. Pure: it
returns an immutable :class:`StudyResult`; files and the report are written by
:mod:`flexlv.report`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from flexlv.campaigns.campaign import CampaignResult, run_campaign
from flexlv.campaigns.robustness import RobustnessResult, robustness_threshold
from flexlv.campaigns.spec import CampaignSpec, paper_dispersions
from flexlv.control.loop_analysis import LoopAnalysis, analyze
from flexlv.control.loop_certificate import LoopCertificate, certify_loop
from flexlv.flight.simulate import SimulationOptions, SimulationResult, simulate
from flexlv.linear.linearize import TrajectoryLinearization, linearize_trajectory
from flexlv.model.modal import ModalAnalysisResult, modal_analysis
from flexlv.model.prepared import Vehicle, as_vehicle
from flexlv.studies.couplings import coupling_study
from flexlv.studies.telemetry import TelemetryComparison, compare_with_telemetry
from flexlv.studies.time_margins import TimeDomainMargins, time_domain_margins
from flexlv.validation import checked_arguments

#: The study's steps, in order (progress display).
STEPS = ("vehicle data", "modal analysis", "nominal flights", "linear models",
         "loop analysis", "Monte-Carlo campaign", "robustness: elliptic", "robustness: notch",
         "time-domain margins", "time-varying certificate")


@dataclass(frozen=True)
class StudySettings:
    """Sizes of the study.

    Attributes
    ----------
    runs_per_level : int
        Random runs per robustness level, besides the corners.
    tolerance : float
        Width at which the robustness bisection stops (relative).
    campaign_runs : int
        Runs of the Monte-Carlo campaign at the paper's spread.
    campaign_spread : float
        Spread of that campaign (the paper's elliptic threshold, 0.34).
    envelope_runs : int
        Stable runs re-flown for the attitude-error envelope.
    workers : int
        Local worker processes.
    campaign_filter : str or None
        Filter of the Monte-Carlo campaign; default the first filter the vehicle declares
        besides notch and elliptic, else ``elliptic`` (the paper's).
    """

    runs_per_level: int = 16
    tolerance: float = 0.01
    campaign_runs: int = 200
    campaign_spread: float = 0.34
    envelope_runs: int = 50
    workers: int = 1
    campaign_filter: str | None = None
    #: Analyse slosh, tail-wags-dog and jet damping (:func:`coupling_study`) when the
    #: vehicle declares tanks or engine inertia (beyond the paper; a few minutes).
    couplings: bool = True
    #: Spacing of the loop analysis's times [s] (the models are made every second; the
    #: design point and burnout are always analysed; the robustness uses every model).
    loop_every_s: float = 1.0
    #: Axes whose time-domain margins (:func:`time_domain_margins`: loop gain up and down
    #: and an added delay, bisected on nonlinear flights) are measured; () for none.
    time_margin_axes: tuple[str, ...] = ("pitch", "yaw")
    #: Measure them for the campaign's filter only (else for every filter compared).
    time_margins_campaign_filter_only: bool = False
    #: Final bracket widths of those bisections: gain [dB] and delay [s].
    time_margin_tolerances: tuple[float, float] = (0.05, 0.002)
    #: Re-fly the campaign's sample and the robustness levels that set each threshold at
    #: half the step (the step check; a quick study leaves it out: it doubles the cost of
    #: the levels it checks).
    step_checks: bool = True
    #: Certify the time-varying pitch loop of every filter along the whole flight, with
    #: the certified gain bounds (:func:`certify_loop`; about a minute per filter on two
    #: cores; a quick study leaves it out).
    certificate: bool = True
    #: Certify only this many seconds from the design point (None: the whole flight).
    certificate_span_s: float | None = None
    #: Certify the campaign's filter only (else every filter compared).
    certificate_campaign_filter_only: bool = False

    @classmethod
    def quick(cls, workers: int = 1) -> StudySettings:
        """A study in under a minute: corners only, 4 % bisection width, 32 runs, no
        coupling study, the loops analysed every 5 s, the time-domain margins of the
        campaign's filter in pitch to 0.5 dB and 10 ms, no step check, the time-varying
        certificate of the campaign's filter over the second after the design point (gain
        bounds to 1 dB).

        Parameters
        ----------
        workers : int, optional
            Number of local worker processes (default 1).
        """
        return cls(runs_per_level=0, tolerance=0.04, campaign_runs=32, envelope_runs=8,
                   workers=workers, couplings=False, loop_every_s=5.0,
                   time_margin_axes=("pitch",), time_margins_campaign_filter_only=True,
                   time_margin_tolerances=(0.5, 0.01), step_checks=False,
                   certificate_span_s=1.0, certificate_campaign_filter_only=True)


@dataclass(frozen=True)
class StudyResult:
    """Everything the study computed (immutable).

    Attributes
    ----------
    vehicle : str
        Name or path given.
    vehicle_file : VehicleFile
        The validated vehicle.
    prepared : Vehicle
        The prepared vehicle every step used.
    settings : StudySettings
    modes : ModalAnalysisResult or None
        None when the vehicle has no beam model.
    flights : dict
        ``"rigid"``, ``"notch"``, ``"elliptic"``, ``"none"``: the nonlinear flights with the
        vehicle file's wind.
    linearization : TrajectoryLinearization
    loops : dict
        ``"notch"``, ``"elliptic"``, ``"none"``: :class:`LoopAnalysis`.
    campaign : CampaignResult
        The Monte-Carlo campaign (elliptic filter, ``settings.campaign_spread``).
    robustness : dict
        One :class:`RobustnessResult` per filter of ``filters``.
    filters : tuple of str
        The filters compared (:func:`study_filters`); ``flights`` and ``loops`` also hold
        ``"none"``.
    step_times_s : dict
        Wall time of each step [s].
    """

    vehicle: str
    vehicle_file: object = field(repr=False)
    prepared: Vehicle = field(repr=False)
    settings: StudySettings
    modes: ModalAnalysisResult | None = field(repr=False)
    flights: dict[str, SimulationResult] = field(repr=False)
    linearization: TrajectoryLinearization = field(repr=False)
    loops: dict[str, LoopAnalysis] = field(repr=False)
    campaign: CampaignResult = field(repr=False)
    robustness: dict[str, RobustnessResult] = field(repr=False)
    filters: tuple[str, ...] = ("notch", "elliptic")
    step_times_s: dict[str, float] = field(default_factory=dict)
    #: Slosh / tail-wags-dog / jet-damping study (:class:`CouplingStudy`), or None.
    couplings: object | None = field(default=None, repr=False)
    #: Time-domain margins by filter (:class:`TimeDomainMargins`), with the flight loop's
    #: frequency-domain margins beside them.
    time_margins: dict[str, TimeDomainMargins] = field(default_factory=dict, repr=False)
    #: The rigid nominal flight against flown telemetry (:class:`TelemetryComparison`),
    #: when the vehicle file names a data set (``[reference] telemetry``), else None.
    telemetry: TelemetryComparison | None = field(default=None, repr=False)
    #: The time-varying certificate of each filter's pitch loop (:class:`LoopCertificate`).
    certificates: dict[str, LoopCertificate] = field(default_factory=dict, repr=False)

    @property
    def is_paper_vehicle(self) -> bool:
        """True when the vehicle file declares the paper this project reproduces
        (``[reference] paper = "arXiv 2309.13032"``): its numbers then apply. The flag is
        read from the file, so the file loaded by name or by path is treated the same."""
        return _declares_paper(self.vehicle_file)


#: The identifier a vehicle file's ``[reference] paper`` carries for the paper whose numbers
#: the report compares with ("Modelling, Simulation, and Control of a Flexible Space Launch
#: Vehicle"); compared without case or spaces.
PAPER_REFERENCE = "arXiv 2309.13032"


def _normalised(text: str) -> str:
    return "".join(text.split()).lower()


def _declares_paper(vehicle_file: object) -> bool:
    ref = getattr(getattr(vehicle_file, "reference", None), "paper", None)
    return ref is not None and _normalised(ref) == _normalised(PAPER_REFERENCE)


def study_filters(vehicle: Vehicle) -> tuple[str, ...]:
    """The filters a study compares: the built-in or declared ``notch`` and ``elliptic``,
    then every other filter the vehicle file declares (``none`` is always flown beside).

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle.
    """
    names = ["notch", "elliptic"] if vehicle.modes is not None else ["elliptic"]
    names += [n for n in vehicle.declared_filters if n not in names and n != "butterworth"]
    return tuple(names)


def study_steps(vehicle: Vehicle, settings: StudySettings | None = None) -> tuple[str, ...]:
    """The study's steps on a vehicle, in order (one robustness step per filter, the
    time-domain margins if the settings ask for them, the telemetry comparison if the
    vehicle file names a data set).

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle.
    settings : StudySettings, optional
        The study's sizes (default: the full study).
    """
    st = settings or StudySettings()
    return (*STEPS[:6], *(f"robustness: {n}" for n in _robustness_order(vehicle)),
            *(("time-domain margins",) if st.time_margin_axes else ()),
            *(("time-varying certificate",) if st.certificate else ()),
            *(("telemetry",) if vehicle.file.reference.telemetry is not None else ()))


def _robustness_order(vehicle: Vehicle) -> list[str]:
    """The study's filters in the order their robustness is searched (the paper's
    elliptic, then notch, then the vehicle's own)."""
    return sorted(study_filters(vehicle), key=lambda n: (n != "elliptic", n != "notch"))


@checked_arguments
def reproduce_study(vehicle: Vehicle | str = "falcon9", settings: StudySettings | None = None,
                    *, on_step: Callable[[str], None] | None = None) -> StudyResult:
    """Run the paper's whole study on a vehicle.

    Parameters
    ----------
    vehicle : Vehicle or str
        A prepared vehicle, or a bundled name or path of a vehicle file (prepared once).
    settings : StudySettings, optional
        Sizes (default: the full study; :meth:`StudySettings.quick` for a fast one).
    on_step : callable, optional
        Called with each step's name (from :data:`STEPS`) as it starts.
    """
    st = settings or StudySettings()
    times: dict[str, float] = {}
    clock = [time.perf_counter(), STEPS[0]]

    def step(name: str) -> None:
        now = time.perf_counter()
        times[clock[1]] = now - clock[0]
        clock[0], clock[1] = now, name
        if on_step:
            on_step(name)

    if on_step:
        on_step(STEPS[0])
    v = as_vehicle(vehicle)
    names = study_filters(v)
    campaign_filter = st.campaign_filter or next(
        (n for n in v.declared_filters if n in names and n not in ("notch", "elliptic")),
        "elliptic")
    step("modal analysis")
    modes = modal_analysis(v) if v.file.structure is not None else None
    step("nominal flights")
    flights = {"rigid": simulate(v, SimulationOptions(rigid=True))}
    for name in (*names, "none"):
        flights[name] = simulate(v, SimulationOptions(bending_filter=name))
    step("linear models")
    lin = linearize_trajectory(v)
    step("loop analysis")
    lin_loops = lin if st.loop_every_s <= 1.0 else lin.every(st.loop_every_s)
    loops = {name: analyze(v, name, linearization=lin_loops) for name in names}
    # the unfiltered loop is the paper's counter-example (unstable in pitch): its yaw, roll
    # and engine loops add nothing to the study and cost a third of the loop analysis
    loops["none"] = analyze(v, "none", linearization=lin_loops, axes=("pitch",),
                            actuator_loops=False)
    step("Monte-Carlo campaign")
    spec = CampaignSpec(vehicle=v, bending_filter=v.filter(campaign_filter),
                        runs=st.campaign_runs, seed=1,
                        dispersions=paper_dispersions(st.campaign_spread))
    campaign = run_campaign(spec, workers=st.workers, check_step=st.step_checks)
    rob = {}
    for name in _robustness_order(v):
        step(f"robustness: {name}")
        rob[name] = robustness_threshold(v, name, runs_per_level=st.runs_per_level,
                                         tolerance=st.tolerance, workers=st.workers,
                                         linearization=lin, check_step=st.step_checks)
    margins = {}
    if st.time_margin_axes:
        step("time-domain margins")
        gain_tol, delay_tol = st.time_margin_tolerances
        for name in ((campaign_filter,) if st.time_margins_campaign_filter_only else names):
            margins[name] = time_domain_margins(
                v, name, axes=tuple(st.time_margin_axes), gain_tolerance_db=gain_tol,
                delay_tolerance_s=delay_tol, linearization=lin)
    certificates = {}
    if st.certificate:
        step("time-varying certificate")
        span = None
        if st.certificate_span_s is not None:
            t_design = float(lin.times[lin.design_index])
            t_start = min(t_design, float(lin.times[-1]) - st.certificate_span_s)
            span = (max(float(lin.times[0]), t_start), t_start + st.certificate_span_s)
        for name in ((campaign_filter,) if st.certificate_campaign_filter_only else names):
            certificates[name] = certify_loop(
                v, name, lin, window_s=span, workers=st.workers,
                tolerance_db=0.1 if span is None else 1.0)
    couplings = None
    vf = v.file
    if st.couplings and ((vf.slosh is not None and vf.slosh.tanks)
                         or vf.propulsion.engine_inertia_kgm2 > 0.0):
        start = time.perf_counter()
        couplings = coupling_study(v, tuple(n for n in names if n in ("elliptic", "notch"))
                                   or names[:1])
        times["couplings"] = time.perf_counter() - start
        clock[0] = time.perf_counter()
    comparison = None
    if vf.reference.telemetry is not None:
        step("telemetry")
        comparison = compare_with_telemetry(v)
    step("done")
    return StudyResult(vehicle=str(vehicle) if not isinstance(vehicle, Vehicle) else v.key
                       or v.name, vehicle_file=v.file, prepared=v, settings=st, modes=modes,
                       flights=flights, linearization=lin, loops=loops, campaign=campaign,
                       robustness=rob, filters=names, step_times_s=times,
                       couplings=couplings, time_margins=margins, telemetry=comparison,
                       certificates=certificates)
