"""Sensor products (``gnssins export``, and ``process`` for every ``[[sensor]]``): the
exterior orientation of a camera, or the pose of a scanner, at each event in the
project's map frame, with sigmas, from the full-rate solution (trajectory.sbet and
trajectory.smrmsg of an output folder).

Formats (``--format``):

* ``csv``: the contract table (DESIGN.md "Export CSV"); omega-phi-kappa in the camera
  convention of the sensor's ``axes``;
* ``metashape``: Agisoft Metashape's reference import (File > Import Reference, CSV,
  comma-delimited; one ``#`` comment line, then ``Label,X,Y,Z,Omega,Phi,Kappa`` with
  accuracies ``X,Y,Z`` and ``Omega,Phi,Kappa`` as columns 8-13; the rotation convention
  "Omega, Phi, Kappa");
* ``pix4d``: Pix4D's image geolocation and orientation file (no header: a ``#`` comment
  line, then ``imagename,X,Y,Z,omega,phi,kappa,accuracy_horz,accuracy_vert``; the
  horizontal accuracy is the larger of the easting and northing sigmas).

  Both programs define omega-phi-kappa for the photogrammetric camera (x right, y up in
  the image, looking along -z), so these two formats use it whatever ``axes`` says;
* ``sbet``: the scanner's full-rate trajectory as an SBET at the sensor's origin (attitude
  of the sensor frame; velocity ``v + C_nb (w_ib_b x l)``, the IMU's specific force and
  rate turned into the sensor axes) with its smrmsg beside it — what LiDAR software reads.
  It needs no events.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnssins import _core
from gnssins.config import (
    SENSOR_FILE_PATTERNS,
    ExportFormat,
    ExportSection,
    ProcessConfig,
    SensorSection,
    TableFormat,
    load_config,
)
from gnssins.errors import FileFormatError, InputError
from gnssins.io._util import atomic_file
from gnssins.io.events import Events, read_events
from gnssins.io.export import utm_epsg, utm_zone
from gnssins.io.gnss import gnss_outages
from gnssins.io.sbet import (
    ARCMIN,
    read_sbet,
    read_sbet_records,
    read_smrmsg_records,
    sbet_state,
    write_sbet,
    write_smrmsg,
)
from gnssins.io.trajectory import Trajectory
from gnssins.products.mapframe import (
    C_ENU_NED,
    MapFrame,
    camera_to_map,
    decimal_year,
    omega_phi_kappa,
    rz,
)
from gnssins.products.sensor import CAMERA_AXES, at_sensor, interpolate
from gnssins.units import DEG, MGON, WEEK_S

#: The contract columns of the export CSV.
CSV_COLUMNS = (
    "event,time_s,easting_m,northing_m,height_m,omega_deg,phi_deg,kappa_deg,roll_deg,"
    "pitch_deg,heading_deg,sd_easting_m,sd_northing_m,sd_height_m,sd_omega_deg,sd_phi_deg,"
    "sd_kappa_deg"
)
#: File name of each format in an output folder (``process``; the scanner SBET's smrmsg
#: beside it): the config's list, against which sensor names are checked.
FILE_NAMES = dict(zip(("csv", "metashape", "pix4d", "sbet"), SENSOR_FILE_PATTERNS, strict=False))


@dataclass(frozen=True)
class SensorTable:
    """The sensor at its events, in the map frame (angles rad, lengths m)."""

    sensor: SensorSection
    names: list[str]
    time: np.ndarray
    #: (m, 3) easting, northing, height in the frame's height system.
    enh: np.ndarray
    #: (m, 3) omega, phi, kappa for the sensor's camera axes, and for the photogrammetric
    #: convention (the vendor formats).
    opk: np.ndarray
    opk_photogrammetric: np.ndarray
    #: (m, 3) roll, pitch, heading of the sensor frame (NED, true north).
    euler: np.ndarray
    #: (m, 3) sd easting, northing, height and (m, 3) sd omega, phi, kappa (None without
    #: sigmas).
    sd_enh: np.ndarray | None
    sd_opk: np.ndarray | None
    sd_opk_photogrammetric: np.ndarray | None
    #: (m,) whether the event lies in a GNSS outage of the run.
    in_outage: np.ndarray
    frame: str
    #: Whether the CRS is geographic: "easting, northing" are longitude, latitude (deg).
    geographic: bool = False


def map_frame(
    settings: ExportSection, lat_rad: float, lon_rad: float, week: int | None
) -> MapFrame:
    """The :class:`MapFrame` of ``[export]`` ("utm": the zone of the given point; the
    observation epoch from the GPS week when not configured)."""
    crs = settings.crs
    if crs.lower() == "utm":
        zone, north = utm_zone(lat_rad / DEG, lon_rad / DEG)
        crs = f"EPSG:{utm_epsg(zone, north)}"
    epoch = settings.epoch_year
    if epoch is None and week is not None and settings.gnss_frame != ExportSection().gnss_frame:
        epoch = decimal_year(week, 0.0)
    return MapFrame(
        crs=crs,
        gnss_frame=settings.gnss_frame,
        epoch_year=epoch,
        heights=settings.heights,
        geoid=settings.geoid,
    )


def sensor_table(
    traj: Trajectory,
    events: Events,
    sensor: SensorSection,
    frame: MapFrame,
    gnss_outages: Sequence[tuple[float, float]] = (),
    sigmas: tuple[np.ndarray, np.ndarray] | None = None,
    step_s: float | None = None,
) -> SensorTable:
    """The sensor at the events (interpolated from the full-rate ``traj``, or from its
    records around them with ``step_s`` its median step); the sigmas from ``traj.sd`` or
    from ``sigmas`` = (times, (k, 9) sd) such as an smrmsg's (:func:`smrmsg_sigmas`),
    linearly."""
    at = interpolate(traj, events.time_s, events.names, step_s)
    if sigmas is not None:
        st, sd = sigmas
        cols = [np.interp(events.time_s, st, sd[:, j]) for j in range(sd.shape[1])]
        at = Trajectory(state=at.state, sd=np.column_stack(cols))
    poses = at_sensor(at, sensor.lever_arm_m, sensor.boresight_deg)
    lat, lon, h = poses.position.T
    enh = frame.project(lat, lon, h)
    gamma = frame.convergence(lat, lon)
    axes = CAMERA_AXES[sensor.axes] if sensor.kind == "camera" else np.eye(3)

    def opk_of(m: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        return lambda c: omega_phi_kappa(camera_to_map(c, gamma, m))

    f, fp = opk_of(axes), opk_of(CAMERA_AXES["photogrammetric"])
    # camera_to_map: Rz(-gamma) C_ENU_NED c_ns M.
    to_map = rz(-np.asarray(gamma)) @ C_ENU_NED
    sd_enh = None
    if poses.sd_ned is not None:
        c2, s2 = np.cos(gamma) ** 2, np.sin(gamma) ** 2
        sn2, se2 = poses.sd_ned[:, 0] ** 2, poses.sd_ned[:, 1] ** 2
        sd_enh = np.column_stack(
            [np.sqrt(c2 * se2 + s2 * sn2), np.sqrt(s2 * se2 + c2 * sn2), poses.sd_ned[:, 2]]
        )
    t = events.time_s
    outage = np.zeros(t.size, dtype=bool)
    for a, b in gnss_outages:
        outage |= (t > a) & (t < b)
    return SensorTable(
        sensor=sensor,
        names=list(events.names),
        time=t.copy(),
        enh=enh,
        opk=f(poses.c_ns),
        opk_photogrammetric=fp(poses.c_ns),
        euler=poses.euler,
        sd_enh=sd_enh,
        sd_opk=poses.attitude_sd(to_map, axes, "opk"),
        sd_opk_photogrammetric=poses.attitude_sd(to_map, CAMERA_AXES["photogrammetric"], "opk"),
        in_outage=outage,
        frame=frame.describe(),
        geographic=frame.geographic,
    )


def _comment(t: SensorTable, convention: str) -> str:
    s = t.sensor
    return (
        f"# gnssins sensor {s.name} ({s.kind}); {t.frame}; lever arm {list(s.lever_arm_m)} m, "
        f"boresight {list(s.boresight_deg)} deg; omega-phi-kappa for the {convention} camera"
    )


def _sd_or_nan(a: np.ndarray | None, m: int) -> np.ndarray:
    return np.full((m, 3), np.nan) if a is None else a


def write_table(path: str | os.PathLike[str], t: SensorTable, fmt: TableFormat) -> None:
    """Writes the table in ``fmt`` ("csv", "metashape" or "pix4d")."""
    m = t.time.size
    sd_enh, sd_opk = _sd_or_nan(t.sd_enh, m), _sd_or_nan(t.sd_opk, m)
    lines: list[str] = []
    ang = "%.9f"
    # Map coordinates to 0.1 mm; a geographic CRS's degrees to 1e-9 deg (0.1 mm) too.
    xy = "%.9f" if t.geographic else "%.4f"
    coords = [t.enh[:, 0], t.enh[:, 1], t.enh[:, 2]]
    coords_fmt = [xy, xy, "%.4f"]

    def rows(columns: list[np.ndarray], formats: list[str]) -> list[str]:
        # One %-format of a whole row at a time (1e6 events in seconds, not a minute).
        row = ",".join(["%s", *formats])
        values = np.column_stack(columns).tolist()
        return [row % (n, *v) for n, v in zip(t.names, values, strict=True)]

    if fmt == "csv":
        convention = t.sensor.axes if t.sensor.kind == "camera" else "sensor-axes (no camera)"
        lines += [_comment(t, convention), CSV_COLUMNS]
        columns = [t.time, *coords, *(t.opk / DEG).T, *(t.euler / DEG).T, *sd_enh.T]
        columns += list((sd_opk / DEG).T)
        lines += rows(columns, ["%.6f", *coords_fmt, *[ang] * 6, *["%.4f"] * 3, *["%.6f"] * 3])
    elif fmt in ("metashape", "pix4d"):
        sd_p = _sd_or_nan(t.sd_opk_photogrammetric, m)
        lines.append(_comment(t, "photogrammetric"))
        head = [*coords, *(t.opk_photogrammetric / DEG).T]
        head_fmt = [*coords_fmt, *[ang] * 3]
        if fmt == "metashape":
            lines.append(
                "Label,X,Y,Z,Omega,Phi,Kappa,X_accuracy,Y_accuracy,Z_accuracy,"
                "Omega_accuracy,Phi_accuracy,Kappa_accuracy"
            )
            tail = [*sd_enh.T, *(sd_p / DEG).T]
            lines += rows([*head, *tail], [*head_fmt, *["%.4f"] * 3, *["%.6f"] * 3])
        else:
            # The larger horizontal sigma (as Python's max: the first unless the second
            # is larger).
            e, n = sd_enh[:, 0], sd_enh[:, 1]
            horizontal = np.where(n > e, n, e)
            lines += rows([*head, horizontal, sd_enh[:, 2]], [*head_fmt, "%.4f", "%.4f"])
    else:
        raise InputError(f"format {fmt!r}: csv, metashape or pix4d for event tables")
    with atomic_file(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")


def smrmsg_sigmas(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """The times and (k, 9) sigmas (SI: m, m/s, rad) of an smrmsg file."""
    return smrmsg_sigmas_of(read_smrmsg_records(path))


def smrmsg_sigmas_of(msg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The times and (k, 9) sigmas (SI) of (k, 10) smrmsg records."""
    sd = msg[:, 1:].copy()
    sd[:, 6:9] *= ARCMIN
    return msg[:, 0], sd


def write_scanner_sbet(
    sbet_in: Path, smrmsg_in: Path, sensor: SensorSection, sbet_out: Path, smrmsg_out: Path
) -> int:
    """The full-rate SBET and smrmsg at the sensor's origin from an output folder's pair;
    returns the number of records."""
    rec = read_sbet_records(sbet_in)
    out = _sbet_at_sensor(rec, sensor)
    msg = read_smrmsg_records(smrmsg_in)
    t_msg, sd = smrmsg_sigmas(smrmsg_in)
    at = Trajectory(state=interpolate(Trajectory(state=rec[:, 0:10]), t_msg).state, sd=sd)
    poses = at_sensor(at, sensor.lever_arm_m, sensor.boresight_deg)
    sd_att = poses.attitude_sd()
    m = msg.copy()
    assert poses.sd_ned is not None and sd_att is not None
    m[:, 1:4] = poses.sd_ned
    m[:, 7:10] = sd_att / ARCMIN
    write_sbet(sbet_out, out)
    write_smrmsg(smrmsg_out, m)
    return int(out.shape[0])


def _sbet_at_sensor(rec: np.ndarray, sensor: SensorSection) -> np.ndarray:
    bs = [x * DEG for x in sensor.boresight_deg]
    return _core.sbet_at_sensor(np.ascontiguousarray(rec), list(sensor.lever_arm_m), bs)


@dataclass(frozen=True)
class FolderRun:
    """What an output folder offers the export."""

    #: The full-rate solution (no sigmas) and its smrmsg sigmas (:func:`smrmsg_sigmas`).
    traj: Trajectory
    sigmas: tuple[np.ndarray, np.ndarray]
    week: int | None
    outages: list[tuple[float, float]]


def read_folder(folder: str | os.PathLike[str]) -> FolderRun:
    """The full-rate solution with sigmas of an output folder, its GPS week and GNSS
    outages (from summary.json and innovations.csv when there)."""
    d = Path(folder)
    if not d.is_dir():
        raise FileFormatError(d, "no such output folder")
    sbet, msg = d / "trajectory.sbet", d / "trajectory.smrmsg"
    for p in (sbet, msg):
        if not p.is_file():
            raise FileFormatError(p, "missing: run gnssins process with [output] sbet = true")
    traj, sigmas = read_sbet(sbet), smrmsg_sigmas(msg)
    week = None
    summary = d / "summary.json"
    if summary.is_file():
        try:
            week = json.loads(summary.read_text(encoding="utf-8")).get("gps_week")
        except json.JSONDecodeError:
            raise FileFormatError(summary, "not valid JSON") from None
    return FolderRun(traj=traj, sigmas=sigmas, week=week, outages=_outages(d / "innovations.csv"))


def _outages(path: Path) -> list[tuple[float, float]]:

    if not path.is_file():
        return []
    lines = path.read_text(encoding="utf-8").splitlines()
    if not lines:
        return []
    col = {name: i for i, name in enumerate(lines[0].split(","))}
    kind, accepted, comp = col.get("kind", 1), col.get("accepted", 6), col.get("component")
    times = []
    for line in lines[1:]:
        f = line.split(",")
        first = comp is None or f[comp] == "1"
        if len(f) == len(col) and f[kind] == "gnss_position" and f[accepted] == "1" and first:
            times.append(float(f[0]))
    return gnss_outages(np.array(times))


def align_week(events: Events, week: int | None) -> Events:
    """Events from a file that tells its GPS week, in seconds of the run's week."""
    if events.week is None or week is None or events.week == week:
        return events
    return Events(
        time_s=events.time_s + (events.week - week) * WEEK_S,
        names=events.names,
        source=events.source,
        week=week,
    )


def export(
    folder: str | os.PathLike[str],
    sensor_name: str,
    out: str | os.PathLike[str],
    config: str | os.PathLike[str] | None = None,
    events: str | os.PathLike[str] | None = None,
    fmt: ExportFormat = "csv",
    crs: str | None = None,
    heights: str | None = None,
    geoid: str | None = None,
    notes: list[str] | None = None,
) -> SensorTable | int:
    """``gnssins export``: one sensor's products from a finished output folder. The
    sensor and the map frame come from ``config`` (default the folder's
    config.resolved.toml), the options override its ``[export]``; events from
    ``events`` or the config's ``[input] events``. Returns the table, or for
    ``fmt="sbet"`` the number of records written (``out`` and ``out`` with the suffix
    .smrmsg). What the event reader left out is told in ``notes``."""
    d = Path(folder)
    cfg_path = Path(config) if config is not None else d / "config.resolved.toml"
    cfg = load_config(cfg_path)
    try:
        sensor = cfg.find_sensor(sensor_name)
    except KeyError as e:
        raise InputError(f"{cfg_path}: {e.args[0]}") from None
    out_p = Path(out)
    for target in (out_p, out_p.with_suffix(".smrmsg")) if fmt == "sbet" else (out_p,):
        if target.is_dir():
            raise InputError(f"{target}: is a folder (--out names the file to write)")
    if fmt == "sbet":
        return write_scanner_sbet(
            d / "trajectory.sbet",
            d / "trajectory.smrmsg",
            sensor,
            out_p,
            out_p.with_suffix(".smrmsg"),
        )
    run = read_folder(d)
    ev_path = _events_path(cfg, cfg_path, d, events)
    ev = align_week(read_events(ev_path, notes), run.week)
    settings = cfg.export.model_copy(
        update={
            k: v for k, v in (("crs", crs), ("heights", heights), ("geoid", geoid)) if v is not None
        }
    )
    frame = map_frame(settings, float(run.traj.state[0, 1]), float(run.traj.state[0, 2]), run.week)
    try:
        table = sensor_table(run.traj, ev, sensor, frame, run.outages, run.sigmas)
    except InputError as e:
        raise InputError(f"{ev_path}: {e}") from None
    write_table(out_p, table, fmt)
    return table


def _events_path(
    cfg: ProcessConfig, cfg_path: Path, folder: Path, events: str | os.PathLike[str] | None
) -> Path:
    if events is not None:
        return Path(events)
    if cfg.input is None or cfg.input.events is None:
        raise InputError(f"{cfg_path}: no [input] events: name an event file with --events")
    p = Path(cfg.input.events)
    if p.is_absolute():
        return p
    # config.resolved.toml keeps the paths of the original config: its folder is in
    # summary.json.
    base = cfg_path.resolve().parent
    summary = folder / "summary.json"
    if cfg_path.name == "config.resolved.toml" and summary.is_file():
        base = Path(json.loads(summary.read_text(encoding="utf-8")).get("config_dir", base))
    return base / p


def scanner_files(
    cfg: ProcessConfig, folder: Path
) -> list[tuple[Path, Path, list[float], list[float]]]:
    """The SBET pairs ``process`` has the core write for its scanners while the passes run
    (SBET path, smrmsg path, lever arm m, boresight rad)."""
    out = []
    for s in cfg.sensor:
        if s.kind == "scanner":
            sbet = folder / FILE_NAMES["sbet"].format(s.name)
            out.append(
                (
                    sbet,
                    sbet.with_suffix(".smrmsg"),
                    list(s.lever_arm_m),
                    [x * DEG for x in s.boresight_deg],
                )
            )
    return out


def process_events(
    cfg: ProcessConfig, base: Path, week: int | None, notes: list[str]
) -> Events | None:
    """The ``[input] events`` of a run with ``[[sensor]]`` products, in seconds of the run's
    GPS week (read before the run: the passes keep the solution around them), or None."""
    if not cfg.sensor or cfg.input is None or cfg.input.events is None:
        return None
    return align_week(read_events(base / cfg.input.events, notes), week)


def event_trajectory(
    records: tuple[np.ndarray, np.ndarray],
) -> tuple[Trajectory, tuple[np.ndarray, np.ndarray]]:
    """The solution around the events as the passes kept it (``run_filter``'s
    ``event_sbet`` and ``event_smrmsg``: the SBET and smrmsg records that interpolate
    them), as :func:`read_folder` reads the whole files."""
    sbet, msg = records
    return Trajectory(state=sbet_state(sbet)), smrmsg_sigmas_of(msg)


def process_products(
    cfg: ProcessConfig,
    base: Path,
    folder: Path,
    week: int | None,
    events: Events | None,
    records: tuple[np.ndarray, np.ndarray] | None,
    step_s: float,
    gnss_times: np.ndarray,
    notes: list[str],
) -> list[SensorTable]:
    """``process``'s export: for every ``[[sensor]]`` the configured formats at the
    ``events`` (cameras and scanners) into the output folder being written (``folder``; the
    run's GPS week ``week`` dates the map frame),
    from the solution around them the passes kept (``records``, :func:`event_trajectory`;
    ``step_s`` the solution's median step, for the gap test), not from the SBET read
    back."""
    if not cfg.sensor:
        return []
    assert cfg.input is not None
    tables: list[SensorTable] = []
    solution = None if events is None or records is None else event_trajectory(records)
    for sensor in cfg.sensor:
        if events is None or solution is None:
            if sensor.kind == "camera":
                notes.append(f"camera {sensor.name}: no [input] events, so no exterior orientation")
            continue
        traj, sigmas = solution
        frame = map_frame(cfg.export, float(traj.state[0, 1]), float(traj.state[0, 2]), week)
        try:
            table = sensor_table(
                traj, events, sensor, frame, gnss_outages(gnss_times), sigmas, step_s
            )
        except InputError as e:
            raise InputError(f"{base / str(cfg.input.events)}: {e}") from None
        for fmt in cfg.export.formats:
            # Metashape and Pix4D take cameras only.
            if fmt == "csv" or sensor.kind == "camera":
                write_table(folder / FILE_NAMES[fmt].format(sensor.name), table, fmt)
        tables.append(table)
    return tables


def describe(t: SensorTable) -> str:
    """One line on a sensor's products: events, those in GNSS outages, median sigmas."""
    line = f"{t.sensor.name} ({t.sensor.kind}): {t.time.size} events"
    if t.in_outage.any():
        line += f", {int(t.in_outage.sum())} in GNSS outages"
    if t.sd_enh is not None and t.sd_opk is not None:
        h = np.hypot(t.sd_enh[:, 0], t.sd_enh[:, 1])
        v, kappa = np.median(t.sd_enh[:, 2]), np.median(t.sd_opk[:, 2])
        line += (
            f"; median sd horizontal {100 * np.median(h):.1f} cm, height {100 * v:.1f} cm, "
            f"kappa {kappa / MGON:.1f} mgon"
        )
    return line
