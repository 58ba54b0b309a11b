"""The core of ``companion sync``, shared by the command and the daemon: pull the vehicle's
mission, plan it for the autopilot's own guidance settings, densify, push it verified (backup,
write, read back, restore on failure), and keep the state directory's records of it.

Records, per vehicle system id, in ``STATE/synced/`` (all written atomically, schema version
in each file):

- ``sysN-uploaded.json``: what the vehicle read back after our last verified upload (a mission
  that still compares equal to it is ours and is never smoothed again), with the ``settings``
  it was planned with and, for a mission with a takeoff at home (whose climb-out is planned
  along it), the ``launch_heading`` ``{deg, source, why}`` it was planned for (``null``: the
  plan does not depend on it);
- ``sysN-original.json``: the mission that upload replaced (``--force`` re-plans from it);
- ``sysN-pending.json`` and ``sysN-pending-before.json``: written before an upload starts
  (what we mean to store, and what the vehicle had), removed once the upload is verified and
  recorded. Finding them on start means the upload was interrupted (``kill -9``, power loss):
  :func:`recover_pending` then makes the vehicle hold a verified mission again.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum
from pathlib import Path

from companion.autopilot.encoding_choice import (
    STEEP,
    Approach,
    CornerChoice,
    EncodingSettings,
    choose,
)
from companion.autopilot.flight_model import (
    ENCODER_AIRFRAME_STEEP,
    Airframe,
    encoder_airframe,
    flyable_for,
    real_plane_gap_m,
)
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.guidance_plan import (
    GuidancePlan,
    GuidanceSettings,
    bank_for_radius,
    derive,
)
from companion.autopilot.parameters import (
    ARDUPLANE_DEFAULTS,
    GUIDANCE_PARAMETERS,
    ResolvedParameters,
    implausible,
    resolve,
)
from companion.autopilot.predict import MODELS as FORECAST_MODELS
from companion.autopilot.predict import (
    POINT_MASS,
    RIGID_BODY,
    Prediction,
    facing_first,
    flight_items,
    launch,
    mean_altitude_amsl_m,
    place_takeoffs,
    predict,
)
from companion.autopilot.storage import Dialect, ardupilot_stored_form, mismatches
from companion.errors import InputError, Interrupted, LinkError
from companion.geometry.tracking import as_pieces
from companion.link.connection import MavlinkLink, VehicleInfo
from companion.link.safe_write import (
    Changed,
    NotAhead,
    retrying,
    safe_push,
    safe_write_ahead,
)
from companion.link.session import dialect_of
from companion.mission.convert import Home, Smoothed, takeoff_at_home
from companion.mission.formats import items_document, read_items_json, write_items_json
from companion.mission.model import Cmd, Mission, MissionSet, MissionType
from companion.mission.protocol import Download, Result
from companion.pipeline import SmoothingSettings, smooth, smoothed_document
from companion.planning.atmosphere import G_MPS2
from companion.planning.avoidance import Environment
from companion.planning.combined import Plan
from companion.planning.encoding import Encoding
from companion.planning.vehicle import PAPER, Flyable, Vehicle
from companion.service.launch_heading import (
    NOT_ASKED,
    REPLAN_HEADING_DEG,
    LaunchHeading,
    heading_change,
    heading_line,
    read_launch_heading,
)

#: The version of the records' layout; a reader refuses a newer one.
RECORD_SCHEMA = 1

#: how a γ's two arcs meet: "flyable" with a straight for the roll reversal, "paper" as in
#: algorithm.md
TRANSITION_SHAPES = ("flyable", "paper")
#: how arcs become items: chosen per corner by flying the candidates, or densified points
ENCODINGS = ("predictive", "points")



class Action(str, Enum):
    """What a sync did with the mission it found."""

    OURS = "ours"                 #: the vehicle has our last verified upload: nothing to do
    SMOOTHED = "smoothed"         #: smoothed, uploaded and verified
    NOTHING_TO_SMOOTH = "nothing-to-smooth"  #: no corner can be smoothed
    DRY_RUN = "dry-run"           #: planned, nothing uploaded


@dataclass(frozen=True, slots=True)
class SyncOptions:
    sensor_range_m: float = 40.0
    chord_m: float = 2.0
    capacity: int = 655
    attempts: int = 5
    environment: Environment | None = None
    #: "flyable": each γ gets a straight between its arcs sized by the vehicle's
    #: RLL2SRV_TCONST / RLL2SRV_RMAX; "paper": algorithm.md's construction
    transition_shape: str = "flyable"
    #: "predictive": per corner, the encoding (points or NAV_LOITER_TURNS) the ArduPlane
    #: models fly closest (ArduPilot only); "points": every arc densified
    encoding: str = "predictive"
    #: fly the upload with the ArduPlane models (seconds of CPU) and report the forecast
    forecast: bool = True
    #: the model the forecast flies (``predict.MODELS``): "rigid-body" (ArduPlane SITL's plane
    #: as a rigid body, nothing fitted, ~3 s of CPU) or "point-mass" (fitted, ~8× faster)
    forecast_model: str = RIGID_BODY
    #: our own upload is planned again when the vehicle, disarmed, now points more than this
    #: away from the launch heading it was planned for (None: never; ``launch_heading.py``)
    replan_heading_deg: float | None = REPLAN_HEADING_DEG

    def __post_init__(self) -> None:
        if self.encoding not in ENCODINGS:
            raise InputError(f"must be one of {', '.join(ENCODINGS)}, got {self.encoding!r}",
                             field="--encoding")
        if self.forecast_model not in FORECAST_MODELS:
            raise InputError(f"must be one of {', '.join(FORECAST_MODELS)}, got "
                             f"{self.forecast_model!r}", field="--forecast-model")
        if self.transition_shape not in TRANSITION_SHAPES:
            raise InputError(f"must be one of {', '.join(TRANSITION_SHAPES)}, got "
                             f"{self.transition_shape!r}", field="--transition-shape")


@dataclass(frozen=True, slots=True)
class SyncReport:
    action: Action
    document: dict
    summary: list[str]
    pulled: Mission
    uploaded: Mission | None = None   #: what the vehicle read back after our upload


@dataclass(frozen=True, slots=True)
class Records:
    """The state directory's files for one vehicle (see the module docstring)."""

    uploaded: Path
    original: Path
    pending: Path
    pending_before: Path

    @classmethod
    def of(cls, state_dir: Path, system: int) -> Records:
        base = state_dir / "synced"
        return cls(*(base / f"sys{system}-{name}.json"
                     for name in ("uploaded", "original", "pending", "pending-before")))

    def read(self, path: Path) -> Mission | None:
        """The record's mission (``None``: no record); one written by a newer companion, with a
        layout this one does not know, is an error naming the file."""
        if not path.exists():
            return None
        try:
            schema = json.loads(path.read_text()).get("schema", RECORD_SCHEMA)
        except (OSError, ValueError, AttributeError):  # not UTF-8, not JSON, not an object
            schema = RECORD_SCHEMA  # read_items_json says what is wrong with it
        if not isinstance(schema, int) or schema > RECORD_SCHEMA:
            raise InputError(f"record schema {schema!r} is newer than {RECORD_SCHEMA}",
                             source=str(path), field="schema")
        return read_items_json(path).mission

    def write(self, path: Path, mission: Mission, **meta: object) -> None:
        write_items_json(MissionSet(mission), path, private=True, schema=RECORD_SCHEMA, **meta)

    def is_ours(self, pulled: Mission, dialect: Dialect) -> bool:
        ours = self.read(self.uploaded)  # a read-back: compared as it is
        return ours is not None and not mismatches(ours, pulled, dialect, stored=True)

    def changed_settings(self, wanted: dict) -> list[str]:
        """``"sensor_range_m 40 → 80"`` for each setting that differs from those recorded with
        the last upload."""
        try:
            before = json.loads(self.uploaded.read_text()).get("settings", {})
        except (OSError, ValueError, AttributeError):
            before = {}
        return [f"{k} {before.get(k, '?')} → {v}" for k, v in wanted.items()
                if before.get(k) != v]

    def planned_heading(self) -> dict | None:
        """The ``launch_heading`` ``{deg, source, why}`` our last upload was planned for (None:
        no upload, or its plan does not depend on the launch heading)."""
        return planned_heading_of(self.uploaded)

    def snapshot(self) -> tuple[bytes | None, ...]:
        """The four records' bytes (None: no such record), read without taking the state
        directory's lock: a reader compares two snapshots to learn whether another companion
        wrote them in between (each is replaced atomically, so each read is whole)."""
        out: list[bytes | None] = []
        for path in (self.uploaded, self.original, self.pending, self.pending_before):
            try:
                out.append(path.read_bytes())
            except FileNotFoundError:
                out.append(None)
            except OSError as e:
                raise InputError(f"cannot read the record: {e.strerror}", source=str(path),
                                 field="state directory") from None
        return tuple(out)


def planned_heading_of(path: Path) -> dict | None:
    """The ``launch_heading`` recorded in ``path`` (an upload record), if any."""
    try:
        h = json.loads(path.read_text()).get("launch_heading")
    except (OSError, ValueError, AttributeError):  # not UTF-8, not JSON, not an object
        return None
    return h if isinstance(h, dict) and isinstance(h.get("deg"), (int, float)) else None


def plan_settings(options: SyncOptions, params: dict) -> dict:
    """What a sync's plan depends on besides the mission: recorded with each upload, and a
    reason to plan again when it changes."""
    return {"sensor_range_m": options.sensor_range_m, "chord_m": options.chord_m,
            "capacity": options.capacity, "transition_shape": options.transition_shape,
            "encoding": options.encoding,
            **{f"param {k}": v for k, v in params.items()}}


def roll_in_lead_m(vehicle: Vehicle, flyable: Flyable) -> float:
    """How far before a loitered arc the roll-in starts: a quarter of the γ neck (the bank
    reversal's time at the airspeed), the roll from level to the turn's bank centred on the
    tangent point; ArduPlane's firmware roll dynamics when the shape is the paper's."""
    if flyable == PAPER:
        flyable = Flyable(ARDUPLANE_DEFAULTS["RLL2SRV_TCONST"],
                          ARDUPLANE_DEFAULTS["RLL2SRV_RMAX"])
    return replace(vehicle, roll_time_const_s=flyable.roll_time_const_s,
                   roll_rate_max_deg_s=flyable.roll_rate_max_deg_s).neck_m / 4.0


class EncodingChooser:
    """The ``encoder`` of the smoothing: per run, the model-predictive choice of
    :mod:`companion.autopilot.encoding_choice` with the vehicle's parameters; remembers what it
    chose and how long it took, for the report."""

    def __init__(self, resolved: ResolvedParameters, settings: EncodingSettings,
                 mission: Mission | None = None, launch_heading_rad: float | None = None,
                 airframe: Airframe | None = None) -> None:
        params = ArduPlaneParams.from_autopilot(resolved.values, ARDUPLANE_DEFAULTS)
        self.params = replace(params, home_amsl_m=settings.home_amsl_m)
        self.settings = settings
        self.mission = mission
        self.launch_heading_rad = launch_heading_rad
        self.airframe = airframe or encoder_airframe(0.0)
        self.choices: list[CornerChoice] = []
        self.runs = 0  #: runs chosen so far (the first is entered from the launch)
        self.seconds = 0.0
        self.cpu_seconds = 0.0

    def approach(self) -> Approach | None:
        """How the aircraft comes to the mission's first run: ``mission`` (the original, as
        stored) flown by the models from the forecast's launch (:func:`predict.launch`, along
        ``launch_heading_rad``)."""
        if self.mission is None or len(self.mission) < 2:
            return None
        items, takeoffs = flight_items(self.mission, Home.of(self.mission[0]))
        start = launch(items, 1, 0.0, self.params, self.launch_heading_rad)
        return Approach(tuple(place_takeoffs(items, takeoffs, start)), start)

    def __call__(self, plan: Plan) -> Encoding:
        t0, c0 = time.perf_counter(), time.process_time()
        # the first run is come to as the mission before it is stored; later runs after the
        # runs before them, which the handoffs of their own windows carry
        approach = self.approach() if self.runs == 0 else None
        self.runs += 1
        encoding, choices = choose(plan, self.params, self.settings, self.airframe,
                                   approach=approach)
        self.seconds += time.perf_counter() - t0
        self.cpu_seconds += time.process_time() - c0
        self.choices.extend(choices)
        return encoding

    def document(self) -> dict:
        """What ``sync --json`` says of the choice: per corner (in mission order) what was
        kept and each candidate's score (window cross-track RMS plus the corner penalty, m;
        none for a corner with nothing to choose); the time it took."""
        return {"choice_s": round(self.seconds, 3), "choice_cpu_s": round(self.cpu_seconds, 3),
                "roll_in_lead_m": round(self.settings.lead_m, 2),
                "corners": [{"chosen": c.chosen, "loitered_arcs": len(c.spans),
                             "scores": {name: round(sc, 3) if math.isfinite(sc) else None
                                        for name, sc in c.scores}}
                            for c in self.choices]}


def checksum(mission: Mission, dialect: Dialect) -> str:
    """A short digest of the items as stored (home, item 0 of an ArduPilot mission, left out:
    it is the vehicle's own and moves with every boot)."""
    rows = items_document(MissionSet(mission))["mission"]
    if dialect is Dialect.ARDUPILOT:
        rows = rows[1:]
    return hashlib.sha256(json.dumps(rows).encode()).hexdigest()[:16]


def ahead_refusal(mission: Mission, current: int) -> str | None:
    """Why the part of ``mission`` ahead of item ``current`` (the one being flown) cannot be
    planned on its own, or ``None``: a ``DO_JUMP`` ahead that lands before it, or a
    ``DO_CHANGE_SPEED`` before it (the legs ahead are flown at a speed the part does not
    say)."""
    for it in mission.items[current + 1:]:
        if it.command == Cmd.DO_JUMP and int(it.param1) <= current:
            return f"the DO_JUMP at item {it.seq} lands on item {int(it.param1)}, not ahead"
    for it in mission.items[1:current]:
        if it.command == Cmd.DO_CHANGE_SPEED:
            return f"the DO_CHANGE_SPEED at item {it.seq} sets the speed ahead"
    return None


def _renumbered(items: tuple, first_seq: int, shift: int) -> tuple:
    """``items`` numbered from ``first_seq``, ``DO_JUMP`` targets moved by ``shift``."""
    return tuple(replace(it, seq=first_seq + i, param1=it.param1 + shift)
                 if it.command == Cmd.DO_JUMP else replace(it, seq=first_seq + i)
                 for i, it in enumerate(items))


def mission_ahead(mission: Mission, current: int) -> Mission:
    """Home, then the items from ``current`` (the one being flown, now item 1) on: the mission
    the vehicle still flies, so its first corner is the one after the current item (check
    :func:`ahead_refusal` first)."""
    return Mission((mission[0], *_renumbered(mission.items[current:], 1, 1 - current)))


def spliced(mission: Mission, current: int, planned_ahead: Mission,
            seq_map: dict[int, int]) -> Mission:
    """``mission`` up to and with item ``current``, then what follows the current item in
    ``planned_ahead`` (a plan of :func:`mission_ahead`; ``seq_map``: where its items went)."""
    k = seq_map[1]
    return Mission((*mission.items[:current + 1],
                    *_renumbered(planned_ahead.items[k + 1:], current + 1, current - k)))


@dataclass(frozen=True, slots=True)
class PlanningRadius:
    """The radius the transitions are planned at, what the guidance verdict says of arcs at
    that radius, and why it is that radius (the text ``sync`` prints)."""

    radius_m: float
    verdict: str  #: ``guidance.verdict``: how the guidance flies arcs of this radius
    reason: str  #: ``planning radius R m (reason)``


def planning_radius(guidance: GuidancePlan, settings: GuidanceSettings,
                    shape: str) -> PlanningRadius:
    """The radius the transitions are planned at. ``"paper"``: the derived turn radius (the
    bank limit or the L1 law's authority: the tightest turn the aircraft can make), with
    :func:`~companion.autopilot.guidance_plan.derive`'s verdict on it. A ``"flyable"`` plan is
    made for the guidance that flies it: an L1 follower tracks an arc within a few metres only
    while its look-ahead is no longer than the arc's radius (L1 ≤ R,
    :mod:`~companion.autopilot.guidance_plan`), so its arcs are at least the L1 distance, and
    where that is longer than the tightest turn the verdict says so. The paper's guarantee
    holds at any radius: a simple turn is kept only while its closest approach ds is inside
    the sensor range, else the γ passes at dγ (Sec. 3.4.1)."""
    tightest = guidance.turn_radius_m
    if shape == "paper" or guidance.l1_distance_m <= tightest:
        return PlanningRadius(tightest, guidance.verdict, guidance.limited_by)
    return PlanningRadius(
        guidance.l1_distance_m,
        f"{settings.period_name} {settings.period_s:g} s: look-ahead "
        f"{guidance.l1_distance_m:.0f} m is longer than the tightest turn ({tightest:.0f} m), "
        "so the arcs are planned at the look-ahead, which the guidance follows",
        f"the L1 look-ahead, which the guidance follows; the {guidance.limited_by} allows "
        f"{tightest:.1f} m")


def planning_vehicle(guidance: GuidancePlan, radius_m: float | None = None) -> Vehicle:
    """The planner's vehicle for the turn radius R (default the derived one) at the
    groundspeed V (Eq. 1 solved for η: R = V²/(g√(η²−1)))."""
    v = guidance.groundspeed_mps
    k = v * v / (G_MPS2 * (radius_m or guidance.turn_radius_m))
    return Vehicle(v, math.sqrt(1.0 + k * k), g=G_MPS2)


#: a loop's arcs reverse the bank twice in a few seconds (right, left through 300°, right):
#: at the arcs' own radius, where that is the L1 look-ahead, the real plane swung 10–14 m off
#: them and off the leg after (half the cross-track of the Tracking mission at the defaults)
LOOP_OVER_ARCS = 1.5


def planned_flyable(flyable: Flyable, guidance: GuidancePlan, radius_m: float) -> Flyable:
    """``flyable`` for arcs planned at ``radius_m``: a γ's long arcs need the radius the
    airframe sustains at the planning bank (the turn radius over the sustained-turn fraction)
    and no more, so where ``radius_m`` is already that large they keep it (the fraction
    rises to 1); loops turn at the larger of ``radius_m`` and Eq. 2's rv at the bank limit."""
    if flyable == PAPER:
        return flyable
    share = min(1.0, flyable.sustained_turn_fraction * radius_m / guidance.turn_radius_m)
    # the loops: Eq. 2 at the bank limit's load factor, and LOOP_OVER_ARCS times the arcs'
    # radius (at the arcs' lower load factor rv would be 276 m at the defaults, a 2.3 km
    # lead-in loop)
    loop_m = max(planning_vehicle(guidance).rv_m, LOOP_OVER_ARCS * radius_m)
    return replace(flyable, sustained_turn_fraction=share, loop_radius_m=loop_m)


async def read_guidance(link: MavlinkLink, vehicle: VehicleInfo
                        ) -> tuple[GuidanceSettings, dict, ResolvedParameters]:
    """The guidance settings from the parameters read; what was read; every parameter with
    the firmware default for those that did not answer."""
    autopilot = "ardupilot" if vehicle.is_ardupilot else "px4"
    params = await link.read_params(list(GUIDANCE_PARAMETERS[autopilot]))
    wrong = implausible(params)
    if wrong is not None:
        raise LinkError(f"{wrong} (the vehicle's fault: set it on the vehicle); nothing was "
                        "written to it")
    resolved = resolve(autopilot, params)
    settings = (GuidanceSettings.from_ardupilot if vehicle.is_ardupilot
                else GuidanceSettings.from_px4)(resolved.values)
    return settings, params, resolved


def predicted(doc: dict, original: Mission, uploaded: Mission, resolved: ResolvedParameters,
              altitude_amsl_m: float, launch_heading_rad: float | None = None,
              real_gap_m: float = 0.0, model: str = RIGID_BODY) -> Prediction | None:
    """Fly ``uploaded`` as ArduPilot stores it with the ArduPlane models (launched along
    ``launch_heading_rad`` when it is known, else facing the first waypoint); add each
    waypoint's ``predicted_closest_m`` and the overall ``predicted_cross_track_m`` to ``doc``
    (``rms`` and ``max``: expected of the real plane, the models' ``models_rms`` and
    ``real_gap_m``, their own error against the real plane, in quadrature, the models'
    ``models_max`` and ``real_gap_m`` added: :attr:`Prediction.expected_max_m`), flown by
    ``model`` (``predict.MODELS``) with the vehicle's parameters as ``resolved``. None (and
    nothing added) when there is no smoothed path to compare with."""
    if not doc["path"] or not doc["waypoints"]:
        return None
    home = Home.of(original[0])
    stored = Mission([ardupilot_stored_form(it) for it in uploaded.items])
    params = ArduPlaneParams.from_autopilot(resolved.values, ARDUPLANE_DEFAULTS)
    corners = [home.to_local(original[w["index"]]) for w in doc["waypoints"]]
    p = predict(stored, home, params, as_pieces(doc["path"]), corners,
                altitude_amsl_m=altitude_amsl_m, launch_heading_rad=launch_heading_rad,
                real_gap_m=real_gap_m, model=model, autopilot_params=resolved.values)
    for w, closest in zip(doc["waypoints"], p.predicted_m):
        w["predicted_closest_m"] = round(closest, 3)
    doc["predicted_cross_track_m"] = {"rms": round(p.expected_rms_m, 3),
                                      "max": round(p.expected_max_m, 3),
                                      "models_rms": round(p.crosstrack_rms_m, 3),
                                      "models_max": round(p.crosstrack_max_m, 3),
                                      "real_gap_m": round(p.real_gap_m, 3)}
    doc["prediction"] = {"verdict": p.verdict, "completed": p.completed,
                         "worst_corner_m": round(p.worst_corner_m, 3),
                         "navl1_period_s": p.period_s, "model": p.model,
                         "altitude_amsl_m": round(p.altitude_amsl_m, 1)}
    return p


@dataclass(frozen=True, slots=True)
class PlannedUpload:
    """What a sync means to upload: the smoothed mission set, the plans behind it, the report
    document (with the forecast when the autopilot is ArduPilot) and its summary lines."""

    smoothed: MissionSet
    result: Smoothed
    document: dict
    summary: list[str]
    forecast: Prediction | None


def plan_upload(current: MissionSet, settings: GuidanceSettings, params: dict,
                resolved: ResolvedParameters, options: SyncOptions, dialect: Dialect,
                is_ardupilot: bool, from_launch: bool = True,
                launch_heading: LaunchHeading = NOT_ASKED,
                progress: Callable[[str], None] | None = None) -> PlannedUpload:
    """Plan ``current`` (the original mission and the vehicle's fence) for the vehicle's
    guidance ``settings`` (``params`` as read, ``resolved`` with the defaults filled): the
    planning radius and densification from the guidance, the γ shape and the per-corner
    encoding of ``options``, and the forecast of how it will be flown. No link: ``sync`` and
    the benchmarks (``benchmarks/defaults_acceptance.py``) run the same planning.
    ``from_launch``: the mission is flown from a launch at home (not the part ahead of a
    vehicle in flight), so the encoder enters its first run as the models fly there;
    ``launch_heading``: the direction of that launch (read from the vehicle, or assumed
    facing the original's first waypoint), for the encoder and the forecast alike.
    ``progress``, if given, is told of each long step as it starts (seconds each)."""
    say = progress or (lambda _: None)
    original = current.mission
    forecast = None
    # the launch the models fly from: one heading for the encoder's approach and the forecast
    flies_launch = is_ardupilot and len(original) > 1 and (
        options.forecast or options.encoding == "predictive")
    heading_rad = launch_heading.rad
    if heading_rad is None and flies_launch:
        heading_rad = facing_first(flight_items(original, Home.of(original[0]))[0])
    # the guidance at the mission's own altitude (the true airspeed there sets the turns)
    altitude_amsl_m = (mean_altitude_amsl_m(original, Home.of(original[0]))
                       if is_ardupilot and len(original) else 0.0)
    guidance = derive(settings, altitude_amsl_m)
    planning = planning_radius(guidance, settings, options.transition_shape)
    radius_m = planning.radius_m
    vehicle_model = planning_vehicle(guidance, radius_m)
    # the airframe the encoder flies its candidates with: the one that flies like the real
    # plane at the bank of the turns planned (flight_model.encoder_airframe)
    bank_rad = bank_for_radius(radius_m, guidance.groundspeed_mps)
    airframe = encoder_airframe(bank_rad)
    steep = airframe is ENCODER_AIRFRAME_STEEP  # its settings go with it (encoding_choice.STEEP)
    flyable = planned_flyable(flyable_for(options.transition_shape, resolved.values, airframe),
                              guidance, radius_m)
    chooser = (EncodingChooser(resolved, EncodingSettings(
        guidance.acceptance_m, options.chord_m, guidance.point_spacing_m,
        roll_in_lead_m(vehicle_model, flyable), Home.of(original[0]).alt_amsl_m,
        *(STEEP if steep else ())),
        original if from_launch else None, heading_rad, airframe)
        if options.encoding == "predictive" and is_ardupilot and len(original) else None)
    smoothing = SmoothingSettings(
        options.sensor_range_m, vehicle_model.airspeed_mps, vehicle_model.max_load_factor,
        chord_tolerance_m=options.chord_m, capacity=options.capacity,
        acceptance_radius_m=guidance.acceptance_m, max_chord_m=guidance.point_spacing_m,
        environment=options.environment, dialect=dialect, encoder=chooser, flyable=flyable,
        launch_heading_rad=launch_heading.rad)
    say(f"planning {len(original)} items at a {radius_m:.0f} m radius"
        + ("; the point mass flies each corner's candidates" if chooser is not None else ""))
    smoothed, result = smooth(current, smoothing)
    doc = smoothed_document(current, result)
    if chooser is not None:
        doc["encoding"] = chooser.document()
    doc["fence_items"] = len(current.fence)
    doc["uploaded_items"] = 0
    doc["guidance"] = {"params": params, "assumed": {
        n: resolved.values[n] for n in resolved.assumed},
        "altitude_amsl_m": round(altitude_amsl_m, 1), **guidance.to_dict(),
        "verdict": planning.verdict, "planning_radius_m": radius_m}
    if flies_launch:
        doc["guidance"]["launch_heading"] = launch_heading.to_dict(heading_rad)
    doc["warnings"] = [*resolved.warnings(), *doc.get("warnings", []),
                       *([launch_heading.warning] if flies_launch and launch_heading.warning
                         else [])]
    fixes = guidance.fixes if result.runs else ()  # advice for a plan that exists
    summary = [f"guidance: {planning.verdict}", *(f"to fix: {f}" for f in fixes),
               f"planning radius {radius_m:.1f} m ({planning.reason}), point spacing ≤ "
               f"{guidance.point_spacing_m:.1f} m, acceptance radius {guidance.acceptance_m} m",
               *([launch_heading.line(heading_rad)] if flies_launch else []),
               *(f"warning: {w}" for w in doc["warnings"])]
    if result.runs and is_ardupilot and options.forecast:
        # the point mass's own error against the real plane; the rigid body's is not measured
        # to be one (docs/flight-forecast.md)
        gap_m = real_plane_gap_m(airframe) if options.forecast_model == POINT_MASS else 0.0
        say(f"forecasting: the {options.forecast_model} model flies the {len(smoothed.mission)}"
            " items")
        forecast = predicted(doc, original, smoothed.mission, resolved, altitude_amsl_m,
                             heading_rad, gap_m, options.forecast_model)
        if forecast is not None:
            summary.append(forecast.verdict)
    elif result.runs and options.forecast:
        summary.append("no flight forecast: the flight models are ArduPlane's")
    if not result.runs:
        summary.append("no corner can be smoothed")
    return PlannedUpload(smoothed, result, doc, summary, forecast)


#: what a sync for a vehicle flying its mission (the daemon's, ahead of the current item)
#: says of the launch heading: not read, the heading now is no launch's
IN_FLIGHT = LaunchHeading(None, "the vehicle is flying the mission: its heading now is not "
                                "its launch heading")

#: a download the vehicle denies because it is receiving an upload (a ground station's, on
#: another link) is asked again this often, for up to ``pull_mission``'s ``busy_s``
BUSY_POLL_S = 0.1


async def pull_mission(link: MavlinkLink, attempts: int, capacity: int = 65535,
                       busy_s: float = 0.0) -> Mission:
    """The vehicle's mission; a count beyond ``capacity`` items is the vehicle's fault.
    ``busy_s``: while the vehicle answers ``DENIED`` (it is receiving an upload: it never
    hands out a list it is still storing) ask again every :data:`BUSY_POLL_S` for up to this
    long, so the download starts as soon as that upload ends."""
    run = retrying(link.run, attempts)
    loop = asyncio.get_running_loop()
    until = loop.time() + busy_s
    while True:
        out = await run(Download(MissionType.MISSION, capacity))
        if out.result is not Result.DENIED or loop.time() >= until:
            break
        await asyncio.sleep(BUSY_POLL_S)
    if not out.ok or out.mission is None:
        raise LinkError(f"cannot read the vehicle's mission: {out}")
    return out.mission


async def sync_mission(link: MavlinkLink, vehicle: VehicleInfo, state_dir: Path,
                       options: SyncOptions, *, pulled: Mission | None = None,
                       force: bool = False, dry_run: bool = False,
                       flying: Callable[[], int | None] | None = None,
                       lead: int = 0, progress: Callable[[str], None] | None = None
                       ) -> SyncReport:
    """One sync (see the module docstring); ``pulled`` is the mission just downloaded, if the
    caller has it. Our own upload is planned again only with ``force`` or when the settings
    it was planned with (``plan_settings``) have changed.

    ``flying``: the mission is being flown and this gives its current item (the latest
    ``MISSION_CURRENT.seq``): only the part after the current item is planned (the corners
    after it; check :func:`ahead_refusal` first) and written, by
    :func:`~companion.link.safe_write.safe_write_ahead`, which never writes the current item
    (it raises :class:`~companion.link.safe_write.NotAhead` if the vehicle got there first).
    ``lead``: items after the current one kept too (the plane passes them while this plans
    and writes). ``progress``: told of the planning's long steps (:func:`plan_upload`)."""
    dialect = dialect_of(vehicle)
    run = retrying(link.run, options.attempts)
    records = Records.of(state_dir, vehicle.system)
    settings, params, resolved = await read_guidance(link, vehicle)
    # where the launch points (ArduPilot: the forecast and the encoder fly from it); in flight
    # the part ahead is planned and the heading now is no launch's
    launch_heading = (IN_FLIGHT if flying is not None else await read_launch_heading(link)) \
        if vehicle.is_ardupilot else NOT_ASKED
    if pulled is None:
        pulled = await pull_mission(link, options.attempts, options.capacity)
    ours = records.is_ours(pulled, dialect)
    wanted = plan_settings(options, params)
    changed = records.changed_settings(wanted) if ours else []
    # turned on the ground since (disarmed): the climb-out planned is not the one it flies
    turned = heading_change(records.planned_heading(), launch_heading,
                            options.replan_heading_deg) \
        if ours and flying is None and link.armed is False else None
    if turned is not None:
        changed.append(turned)
    if ours and (flying is not None or not force and not changed):  # never re-plan in flight
        doc = {"original_items": len(pulled), "smoothed_items": len(pulled),
               "uploaded_items": 0, "kinds": [], "verified": True, "backup": None,
               "already_synced": True, "waypoints": [], "path": [],
               "planned_launch_heading": (planned := records.planned_heading())}
        return SyncReport(Action.OURS, doc, [
            "the vehicle already has the mission companion sync uploaded last, planned with "
            "these settings; nothing to do (--force re-plans it)",
            *([f"planned for {heading_line(planned)}"] if planned else [])], pulled)
    notes = [f"settings changed since the last sync ({', '.join(changed)}): re-planning "
             "the original mission"] if changed else []
    original = (records.read(records.original) or pulled) if ours else pulled
    now = None if flying is None else flying()
    # the last item kept as it is (0: not started, the whole mission is planned)
    ahead = None if now is None or now < 1 else min(now + lead, len(original) - 2)
    if ahead is not None and (why := ahead_refusal(original, ahead)) is not None:
        raise InputError(f"cannot smooth ahead of item {ahead} in flight: {why}",
                         source="vehicle", field=f"mission[{ahead}]")
    fence = await run(Download(MissionType.FENCE))  # stay inside the vehicle's own
    current = MissionSet(original if ahead is None else mission_ahead(original, ahead),
                         fence.mission if fence.ok and fence.mission else MissionSet().fence)
    if ahead is not None:  # the items kept count against the capacity too
        options = replace(options, capacity=options.capacity - (ahead - 1))
    # seconds of planning and flying the models: in a thread, so that the event loop goes on
    # reading the link meanwhile (heartbeats, MISSION_CURRENT) and a daemon's link does not
    # look dead
    planned = await asyncio.to_thread(plan_upload, current, settings, params, resolved,
                                      options, dialect, vehicle.is_ardupilot, ahead is None,
                                      launch_heading, progress)
    smoothed, result, doc = planned.smoothed, planned.result, planned.document
    upload = smoothed.mission if ahead is None else \
        spliced(original, ahead, smoothed.mission, result.seq_map)
    doc.update(original_items=len(original), smoothed_items=len(upload))
    summary = [*notes, *planned.summary]
    if turned is not None:
        doc["turned"] = turned  # re-planned for it
    if dry_run or not result.runs:
        doc.update(verified=False, backup=None)
        return SyncReport(Action.DRY_RUN if result.runs else Action.NOTHING_TO_SMOOTH, doc,
                          summary + ["nothing uploaded"], pulled)
    # the launch heading this upload is planned for, where its climb-out depends on it
    heading = doc.get("guidance", {}).get("launch_heading") \
        if ahead is None and takeoff_at_home(original) else None
    records.write(records.pending_before, pulled)
    records.write(records.pending, upload, settings=wanted, launch_heading=heading)
    label = f"sys{vehicle.system}"
    try:
        if flying is None:
            report = await safe_push(link.run, MissionSet(upload), dialect=dialect,
                                     state_dir=state_dir, label=label,
                                     attempts=options.attempts, planned_from=pulled)
        else:
            written = await safe_write_ahead(link.run, upload, start=(ahead or 0) + 1,
                                             current=flying, dialect=dialect,
                                             state_dir=state_dir, label=label,
                                             attempts=options.attempts, planned_from=pulled)
    except (NotAhead, Changed, Interrupted) as e:
        # nothing was written, or a signal's rollback verified the previous mission: no
        # upload is pending (otherwise the records make the next start restore it)
        if not isinstance(e, Interrupted) or e.verified:
            records.pending.unlink(missing_ok=True)
            records.pending_before.unlink(missing_ok=True)
        raise
    if flying is None:
        stored, backup, how = report.stored["mission"], report.backup, "uploaded"
    else:
        stored, backup = written.stored, written.backup
        how = (f"written ahead of item {written.current_before} (from item {written.start}, "
               f"{written.method} write)")
        doc["ahead"] = {"current": written.current_before, "start": written.start,
                        "method": written.method, "sent": written.sent,
                        "reloaded": written.reloaded}
    _adopt(records, stored, original, wanted, heading)
    doc.update(verified=True, backup=str(backup), uploaded_items=len(upload))
    summary.append(f"{len(original)} items → {len(upload)} items, {how} and verified; "
                   f"previous mission backed up to {backup}")
    return SyncReport(Action.SMOOTHED, doc, summary, pulled, stored)


def _adopt(records: Records, stored: Mission, original: Mission,
           settings: dict | None = None, launch_heading: dict | None = None) -> None:
    """Record a verified upload (with the settings and launch heading it was planned for),
    then drop the pending records (in that order: a crash between the two leaves a pending
    upload that :func:`recover_pending` finds already verified)."""
    records.write(records.uploaded, stored, settings=settings or {},
                  launch_heading=launch_heading)
    records.write(records.original, original)
    records.pending.unlink(missing_ok=True)
    records.pending_before.unlink(missing_ok=True)


async def recover_pending(link: MavlinkLink, vehicle: VehicleInfo, state_dir: Path,
                          attempts: int = 5) -> str | None:
    """After an interrupted upload: make the vehicle hold a verified mission and the records
    agree with it. ``None`` if no upload was pending, else what was found and done."""
    records = Records.of(state_dir, vehicle.system)
    intended = records.read(records.pending)
    before = records.read(records.pending_before)
    if intended is None or before is None:
        records.pending.unlink(missing_ok=True)
        records.pending_before.unlink(missing_ok=True)
        return None
    dialect = dialect_of(vehicle)
    pulled = await pull_mission(link, attempts)
    if not mismatches(intended, pulled, dialect):
        try:
            settings = json.loads(records.pending.read_text()).get("settings", {})
        except (OSError, json.JSONDecodeError):
            settings = {}
        _adopt(records, pulled, before, settings, planned_heading_of(records.pending))
        return (f"interrupted upload had completed: the vehicle has the smoothed mission "
                f"({len(pulled)} items, verified)")
    if not mismatches(before, pulled, dialect, stored=True):
        records.pending.unlink()
        records.pending_before.unlink()
        return (f"interrupted upload had not started: the vehicle still has its previous "
                f"mission ({len(pulled)} items, verified)")
    report = await safe_push(link.run, MissionSet(before), dialect=dialect,
                             state_dir=state_dir, label=f"sys{vehicle.system}-restore",
                             attempts=attempts)
    records.pending.unlink()
    records.pending_before.unlink()
    return (f"interrupted upload left {len(pulled)} items of a half-written mission: "
            f"restored the previous mission ({len(report.stored['mission'])} items, verified)")
