"""CCSDS Orbit Data Messages (CCSDS 502.0-B-3): ephemerides (OEM, KVN and XML) and maneuvers (OPM, KVN).

A non-jitted NumPy edge, the way GMAT, STK and Orekit exchange trajectories. Epochs are written in UTC;
times inside homa_jax are elapsed SI seconds from a UTC epoch, so a leap second inside a span shows as
23:59:60. Units are those of the standard: km, km/s, km/s^2.
"""
from __future__ import annotations

import datetime as _dt
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple, Sequence

import erfa
import numpy as np
from numpy.typing import ArrayLike

from .constants import SECONDS_PER_DAY
from .time import parse_epoch, tai_minus_utc

OEM_VERSION = "2.0"
OPM_VERSION = "2.0"
FRAMES = ("GCRF", "EME2000")  # the inertial frames we can write; states inside homa_jax are GCRF
TIME_SYSTEMS = {"UTC": None, "TAI": 0.0, "TT": 32.184, "GPS": -19.0}  # offset from TAI (s) of each scale
_STATE_KEYS = ("X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")
OEM_SUFFIX = {"kvn": "oem", "xml": "oem.xml"}  # file name suffix per encoding, as the CLI writes them


class OemSegment(NamedTuple):
    """One OEM segment: its metadata (KEY -> text), comments, times and states."""
    metadata: dict
    comments: list
    t_s: np.ndarray  # (N,) SI seconds from the message's epoch
    states: np.ndarray  # (N, 6) km, km/s in metadata["REF_FRAME"]


class Oem(NamedTuple):
    """An OEM read by `read_oem`: header (KEY -> text), the UTC epoch that times count from, segments."""
    header: dict
    epoch: str
    segments: list

    @property
    def t_s(self) -> np.ndarray:
        return np.concatenate([s.t_s for s in self.segments])

    @property
    def states(self) -> np.ndarray:
        return np.concatenate([s.states for s in self.segments])


# --- epochs ---------------------------------------------------------------------------------------------

def _utc_strings(epoch, t_s) -> list[str]:
    """ISO UTC strings (microseconds) of `t_s` SI seconds after the UTC `epoch`."""
    jd1, jd2 = parse_epoch(epoch)
    tai1, tai2 = jd1, jd2 + float(tai_minus_utc(jd1 + jd2)) / SECONDS_PER_DAY  # homa_jax's own UTC convention
    t = np.asarray(t_s, float)
    return _tai_to_utc_strings(np.full(t.shape, tai1), tai2 + t / SECONDS_PER_DAY)


def _tai_to_utc_strings(tai1, tai2) -> list[str]:
    """ISO UTC strings (microseconds; a leap second as second 60) of TAI two-part Julian dates (arrays)."""
    ymd = erfa.d2dtf("UTC", 6, *erfa.taiutc(tai1, tai2))
    return [f"{y:04d}-{mo:02d}-{d:02d}T{h:02d}:{mi:02d}:{s:02d}.{f:06d}"
            for y, mo, d, (h, mi, s, f) in zip(*ymd[:3], ymd[3])]


def _now() -> str:
    """CREATION_DATE: the present UTC time to the second."""
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")


_EPOCH = re.compile(r"^(\d{4})-(?:(\d{2})-(\d{2})|(\d{3}))T(\d{2}):(\d{2}):(\d{2}(?:\.\d*)?)Z?$")


def _tai_jd(text: str, time_system: str) -> tuple[float, float]:
    """TAI two-part Julian date of a CCSDS epoch (calendar or day-of-year form) in a time system."""
    m = _EPOCH.match(text.strip())
    if not m:
        raise ValueError(f"epoch {text!r} is not a CCSDS time like 2024-01-01T00:00:00.000")
    y, mo, d, doy, hh, mi = (int(g) if g else None for g in m.groups()[:6])
    sec = float(m.group(7))
    if doy is not None:
        date = _dt.date(y, 1, 1) + _dt.timedelta(days=doy - 1)
        mo, d = date.month, date.day
    scale = "UTC" if time_system == "UTC" else "TAI"
    try:
        jd1, jd2 = erfa.dtf2d(scale, y, mo, d, hh, mi, sec)
    except (ValueError, erfa.ErfaError) as exc:
        raise ValueError(f"epoch {text!r}: {str(exc).split(' of ')[-1].strip(chr(34))}") from None
    if time_system == "UTC":
        return erfa.utctai(jd1, jd2)
    return jd1, jd2 - TIME_SYSTEMS[time_system] / SECONDS_PER_DAY


# --- writing --------------------------------------------------------------------------------------------

def _segments(ts, states) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(t (N,), states (N, 6))]: one array pair, or sequences of them (one per segment)."""
    if not (isinstance(ts, (list, tuple)) and len(ts) and np.ndim(ts[0]) == 1):
        ts, states = [ts], [states]
    if len(ts) != len(states) or len(ts) == 0:
        raise ValueError(f"ts and states must hold the same number (>= 1) of segments, got {len(ts)} and {len(states)}")
    out, last = [], -np.inf
    for k, (t, x) in enumerate(zip(ts, states)):
        t, x = np.asarray(t, float), np.asarray(x, float)
        if t.ndim != 1 or x.shape != (t.size, 6) or t.size == 0:
            raise ValueError(f"states of segment {k} must have shape (len(ts), 6) = ({t.size}, 6), got {x.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
            raise ValueError(f"ts and states of segment {k} must be finite")
        if np.any(np.diff(t) <= 0) or t[0] < last:
            raise ValueError(f"ts of segment {k} must increase, and no segment may start before the previous ends")
        out.append((t, x))
        last = t[-1]
    return out


def _in_frame(states: np.ndarray, frame: str) -> np.ndarray:
    """GCRF states in `frame`: EME2000 differs from GCRF by the constant IAU 2000 frame bias."""
    if frame == "GCRF":
        return states
    rb = erfa.bp00(2451545.0, 0.0)[0]  # frame bias matrix, GCRS -> mean J2000
    return np.concatenate([states[:, :3] @ rb.T, states[:, 3:] @ rb.T], axis=1)


def _check_choice(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}")



def write_oem(path: str | Path, epoch: str | tuple[float, float], ts: ArrayLike | Sequence[ArrayLike],
              states: ArrayLike | Sequence[ArrayLike], object_name: str = "homa_jax object", object_id: str = "UNKNOWN",
              frame: str = "GCRF", center: str = "EARTH", format: str | None = None,
              originator: str = "homa_jax", comments: Sequence[str] = ()) -> Path:
    """Write an OEM 2.0 ephemeris of GCRF states.

    Args:
        path: file to write; `format` defaults to "xml" for a .xml suffix, else "kvn".
        epoch: UTC epoch (ISO string, datetime or (jd1, jd2)) that `ts` counts from.
        ts: (N,) SI seconds from the epoch, or a sequence of such arrays, one per segment (split a
            trajectory at its burns: segment k ends at the burn before it, segment k + 1 starts there).
        states: (N, 6) GCRF states (km, km/s), or a sequence matching `ts`.
        frame: "GCRF", or "EME2000" (states rotated by the frame bias).
        center: CENTER_NAME, e.g. "EARTH".
        comments: lines for the header's COMMENT.
    Returns:
        the path written.
    Raises:
        ValueError naming the argument: bad shapes, non-finite values, decreasing times, unknown frame.
    """
    _check_choice("frame", frame, FRAMES)
    path = Path(path)
    format = format or ("xml" if path.suffix.lower() == ".xml" else "kvn")
    _check_choice("format", format, ("kvn", "xml"))
    segments = [(_utc_strings(epoch, t), _in_frame(x, frame)) for t, x in _segments(ts, states)]
    header = {"CREATION_DATE": _now(),
              "ORIGINATOR": originator}
    metas = [{"OBJECT_NAME": object_name, "OBJECT_ID": object_id, "CENTER_NAME": center.upper(),
              "REF_FRAME": frame, "TIME_SYSTEM": "UTC", "START_TIME": e[0], "STOP_TIME": e[-1]}
             for e, _ in segments]
    text = (_oem_xml if format == "xml" else _oem_kvn)(header, list(comments), metas, segments)
    path.write_text(text)
    return path


def _row(epoch, state) -> str:
    return epoch + " " + " ".join(f"{v:.16e}" for v in state)


def _oem_kvn(header, comments, metas, segments) -> str:
    lines = [f"CCSDS_OEM_VERS = {OEM_VERSION}"] + [f"COMMENT {c}" for c in comments]
    lines += [f"{k} = {v}" for k, v in header.items()]
    for meta, (epochs, states) in zip(metas, segments):
        lines += ["", "META_START"] + [f"{k} = {v}" for k, v in meta.items()] + ["META_STOP", ""]
        lines += [_row(e, x) for e, x in zip(epochs, states)]
    return "\n".join(lines) + "\n"


def _oem_xml(header, comments, metas, segments) -> str:
    root = ET.Element("oem", {"id": "CCSDS_OEM_VERS", "version": OEM_VERSION})
    head = ET.SubElement(root, "header")
    for c in comments:
        ET.SubElement(head, "COMMENT").text = c
    for k, v in header.items():
        ET.SubElement(head, k).text = v
    body = ET.SubElement(root, "body")
    for meta, (epochs, states) in zip(metas, segments):
        seg = ET.SubElement(body, "segment")
        m = ET.SubElement(seg, "metadata")
        for k, v in meta.items():
            ET.SubElement(m, k).text = v
        data = ET.SubElement(seg, "data")
        for e, x in zip(epochs, states):
            sv = ET.SubElement(data, "stateVector")
            ET.SubElement(sv, "EPOCH").text = e
            for k, v in zip(_STATE_KEYS, x):
                ET.SubElement(sv, k).text = f"{v:.16e}"
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_opm_maneuvers(path: str | Path, epoch: str | tuple[float, float], state0: ArrayLike, times: ArrayLike,
                        dv: ArrayLike, object_name: str = "homa_jax object",
                        object_id: str = "UNKNOWN", mass_kg: float = 1000.0, center: str = "EARTH",
                        originator: str = "homa_jax", comments: Sequence[str] = (),
                        numbers: Sequence[int] | None = None) -> Path:
    """Write an OPM 2.0 (KVN) with the initial GCRF state and one impulsive maneuver per burn.

    Args:
        epoch: UTC epoch of `state0` and the origin of `times`.
        state0: (6,) GCRF state (km, km/s) at the epoch.
        times: (K,) burn times, SI seconds from the epoch.
        dv: (K, 3) impulses in GCRF (km/s); each is written with zero duration and zero mass change.
        mass_kg: the spacecraft mass the standard asks for with maneuvers (not used by homa_jax).
        numbers: (K,) the impulses' numbers in their comments (default 1..K).
    """
    state0 = np.asarray(state0, float)
    times, dv = np.asarray(times, float), np.asarray(dv, float)
    if state0.shape != (6,) or not np.all(np.isfinite(state0)):
        raise ValueError(f"state0 must be a finite (6,) state, got shape {state0.shape}")
    if times.ndim != 1 or dv.shape != (times.size, 3) or not (np.all(np.isfinite(times)) and np.all(np.isfinite(dv))):
        raise ValueError(f"times (K,) and dv (K, 3) must be finite and match, got {times.shape} and {dv.shape}")
    if not mass_kg > 0:
        raise ValueError(f"mass_kg must be positive, got {mass_kg}")
    numbers = np.arange(1, times.size + 1) if numbers is None else np.asarray(numbers)
    if numbers.shape != times.shape:
        raise ValueError(f"numbers must have one entry per burn ({times.size}), got shape {numbers.shape}")
    epochs = _utc_strings(epoch, np.concatenate([[0.0], times]))
    lines = [f"CCSDS_OPM_VERS = {OPM_VERSION}"] + [f"COMMENT {c}" for c in comments]
    lines += [f"CREATION_DATE = {_now()}",
              f"ORIGINATOR = {originator}", "",
              f"OBJECT_NAME = {object_name}", f"OBJECT_ID = {object_id}", f"CENTER_NAME = {center.upper()}",
              "REF_FRAME = GCRF", "TIME_SYSTEM = UTC", "", f"EPOCH = {epochs[0]}"]
    lines += [f"{k} = {v:.16e}" for k, v in zip(_STATE_KEYS, state0)]
    lines += ["", f"MASS = {mass_kg:.3f}", "SOLAR_RAD_AREA = 0.0", "SOLAR_RAD_COEFF = 0.0", "DRAG_AREA = 0.0",
              "DRAG_COEFF = 0.0"]
    for k, e, d in zip(numbers, epochs[1:], dv):
        lines += ["", f"COMMENT impulse {k}, |dv| = {np.linalg.norm(d):.6f} km/s",
                  f"MAN_EPOCH_IGNITION = {e}", "MAN_DURATION = 0.0", "MAN_DELTA_MASS = 0.0",
                  "MAN_REF_FRAME = GCRF"]
        lines += [f"MAN_DV_{i + 1} = {v:.16e}" for i, v in enumerate(d)]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path


# --- reading --------------------------------------------------------------------------------------------

def read_oem(path) -> Oem:
    """Read an OEM (KVN or XML; versions 1, 2 and 3): states, metadata and comments of every segment.

    Times are SI seconds from the first epoch of the first segment, which `Oem.epoch` gives in UTC.
    Raises:
        ValueError naming the line (KVN) or element (XML): a bad header, missing metadata, an unknown
        time system, a malformed data line, epochs that go backwards.
    """
    path = Path(path)
    text = path.read_text()
    raw = _parse_xml(text, path) if text.lstrip().startswith("<") else _parse_kvn(text, path)
    header, segments = raw
    tai0 = None
    out = []
    for meta, comments, rows in segments:
        where = meta.pop("_where")
        for key in ("OBJECT_NAME", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM", "START_TIME", "STOP_TIME"):
            if key not in meta:
                raise ValueError(f"{path}: {where}: the metadata has no {key}")
        scale = meta["TIME_SYSTEM"].upper()
        if scale not in TIME_SYSTEMS:
            raise ValueError(f"{path}: {where}: TIME_SYSTEM {meta['TIME_SYSTEM']!r} is not one of {', '.join(TIME_SYSTEMS)}")
        t, x = [], []
        for line_where, epoch, values in rows:
            try:
                jd = _tai_jd(epoch, scale)
            except ValueError as exc:
                raise ValueError(f"{path}: {line_where}: {exc}") from None
            if tai0 is None:
                tai0 = jd
            t.append(((jd[0] - tai0[0]) + (jd[1] - tai0[1])) * SECONDS_PER_DAY)
            if len(t) > 1 and t[-1] <= t[-2]:
                raise ValueError(f"{path}: {line_where}: epoch {epoch} does not come after the one before it")
            if out and len(t) == 1 and t[0] < out[-1].t_s[-1]:
                raise ValueError(f"{path}: {line_where}: the segment starts before the previous one ends")
            x.append(values)
        if not t:
            raise ValueError(f"{path}: {where}: the segment has no data lines")
        out.append(OemSegment(meta, comments, np.array(t), np.array(x)))
    if not out:
        raise ValueError(f"{path}: no segment (META_START ... META_STOP) found")
    return Oem(header, _tai_to_utc_strings(np.array([tai0[0]]), np.array([tai0[1]]))[0] + "Z", out)


def _state_values(fields, where, path) -> list[float]:
    try:
        values = [float(v) for v in fields]
    except ValueError:
        raise ValueError(f"{path}: {where}: a data line is an epoch and 6 or 9 numbers") from None
    if len(values) not in (6, 9) or not np.all(np.isfinite(values)):
        raise ValueError(f"{path}: {where}: a data line is an epoch and 6 or 9 finite numbers, got {len(values)}")
    return values[:6]


def _parse_kvn(text, path):
    lines = text.splitlines()
    first = next((i for i, l in enumerate(lines) if l.strip()), None)
    if first is None or not re.match(r"^\s*CCSDS_OEM_VERS\s*=\s*[123]\.\d+\s*$", lines[first]):
        raise ValueError(f"{path}: line {1 if first is None else first + 1}: an OEM starts with "
                         "'CCSDS_OEM_VERS = 2.0' (or 1.0, 3.0)")
    header, segments, meta, in_cov = {}, [], None, False
    for n, line in enumerate(lines[first + 1:], start=first + 2):
        s = line.strip()
        where = f"line {n}"
        if not s:
            continue
        if s == "META_START":
            meta = {"_where": where}
            segments.append((meta, [], []))
            continue
        if s == "META_STOP":
            if meta is None:
                raise ValueError(f"{path}: {where}: META_STOP without META_START")
            meta = None
            continue
        if s in ("COVARIANCE_START", "COVARIANCE_STOP"):
            in_cov = s == "COVARIANCE_START"
            continue
        if in_cov:
            continue
        if s.startswith("COMMENT"):
            if segments:
                segments[-1][1].append(s[7:].strip())
            continue
        if "=" in s and not s[0].isdigit():
            key, value = (p.strip() for p in s.split("=", 1))
            if meta is not None:
                meta[key] = value
            elif not segments:
                header[key] = value
            else:
                raise ValueError(f"{path}: {where}: {key} outside a metadata block")
            continue
        if meta is not None or not segments:
            raise ValueError(f"{path}: {where}: a data line outside a segment's data")
        fields = s.split()
        segments[-1][2].append((where, fields[0], _state_values(fields[1:], where, path)))
    for key in ("CREATION_DATE", "ORIGINATOR"):
        if key not in header:
            raise ValueError(f"{path}: line {first + 2}: the header has no {key}")
    return header, segments


def _parse_xml(text, path):
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"{path}: not well-formed XML: {exc}") from None
    strip = lambda tag: tag.rsplit("}", 1)[-1]  # noqa: E731  (namespaces are optional in NDM/XML)
    if strip(root.tag) != "oem":
        raise ValueError(f"{path}: the root element is <{strip(root.tag)}>, not <oem>")
    def child(node, name):
        return next((c for c in node if strip(c.tag) == name), None)
    head = child(root, "header")
    if head is None:
        raise ValueError(f"{path}: <oem> has no <header>")
    header = {strip(c.tag): (c.text or "").strip() for c in head if strip(c.tag) != "COMMENT"}
    body = list(child(root, "body") if child(root, "body") is not None else [])
    pairs = [(child(seg, "metadata"), child(seg, "data")) for seg in body if strip(seg.tag) == "segment"]
    if not pairs:  # a body of <metadata>, <data> pairs without <segment> (as Orekit 13's EphemerisOemWriter does)
        metas = [c for c in body if strip(c.tag) == "metadata"]
        datas = [c for c in body if strip(c.tag) == "data"]
        pairs = list(zip(metas, datas)) if len(metas) == len(datas) else [(None, None)]
    segments = []
    for k, (meta_el, data) in enumerate(pairs):
        where = f"<segment> {k + 1}"
        if meta_el is None or data is None:
            raise ValueError(f"{path}: {where} needs <metadata> and <data>")
        meta = {strip(c.tag): (c.text or "").strip() for c in meta_el if strip(c.tag) != "COMMENT"}
        meta["_where"] = where
        comments = [(c.text or "").strip() for c in list(meta_el) + list(data) if strip(c.tag) == "COMMENT"]
        rows = []
        for j, sv in enumerate(c for c in data if strip(c.tag) == "stateVector"):
            values = {strip(c.tag): (c.text or "").strip() for c in sv}
            sv_where = f"{where}, <stateVector> {j + 1}"
            if "EPOCH" not in values or any(key not in values for key in _STATE_KEYS):
                raise ValueError(f"{path}: {sv_where} needs EPOCH and {', '.join(_STATE_KEYS)}")
            rows.append((sv_where, values["EPOCH"], _state_values([values[key] for key in _STATE_KEYS], sv_where, path)))
        segments.append((meta, comments, rows))
    return header, segments
