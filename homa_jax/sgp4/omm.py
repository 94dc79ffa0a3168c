"""CCSDS Orbit Mean-Elements Messages (OMM, CCSDS 502.0-B-3) in XML, JSON and CSV, to and from TLE records.

The keywords are those of the OMM standard as CelesTrak and Space-Track publish them (JSON: a list of
objects; CSV: one header row; XML: <ndm><omm><body><segment> with metadata, meanElements and
tleParameters), the layout that python-sgp4's `sgp4.omm` reads. OMM carries the same SGP4 mean elements
as a TLE, so every record goes through `TLE` and the same SGP4 initialisation.
"""
from __future__ import annotations

import csv
import datetime as dt
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

from sgp4 import omm as _sgp4_omm

from .tle import TLE, TLEError, format_tle, parse_tle

METADATA = ["OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM", "MEAN_ELEMENT_THEORY"]
MEAN_ELEMENTS = ["EPOCH", "MEAN_MOTION", "ECCENTRICITY", "INCLINATION", "RA_OF_ASC_NODE", "ARG_OF_PERICENTER",
                 "MEAN_ANOMALY"]
TLE_PARAMETERS = ["EPHEMERIS_TYPE", "CLASSIFICATION_TYPE", "NORAD_CAT_ID", "ELEMENT_SET_NO", "REV_AT_EPOCH",
                  "BSTAR", "MEAN_MOTION_DOT", "MEAN_MOTION_DDOT"]
KEYS = METADATA + MEAN_ELEMENTS + TLE_PARAMETERS
_REQUIRED = MEAN_ELEMENTS + ["NORAD_CAT_ID", "BSTAR", "MEAN_MOTION_DOT", "MEAN_MOTION_DDOT"]


def _object_id(designator: str, year: int) -> str:
    """'18047G' -> '2018-047G' (the launch year's century follows the TLE rule 57-99 / 00-56)."""
    if not designator:
        return ""
    yy = int(designator[:2])
    return f"{yy + (1900 if yy >= 57 else 2000)}-{designator[2:]}"


def tle_to_omm(tle: TLE) -> dict:
    """OMM keywords of one TLE record (strings, numbers as the TLE prints them)."""
    return {
        "OBJECT_NAME": tle.name, "OBJECT_ID": _object_id(tle.intl_designator, tle.epoch_year),
        "CENTER_NAME": "EARTH", "REF_FRAME": "TEME", "TIME_SYSTEM": "UTC", "MEAN_ELEMENT_THEORY": "SGP4",
        "EPOCH": tle.epoch_iso().rstrip("Z"), "MEAN_MOTION": repr(tle.mean_motion_rev_day),
        "ECCENTRICITY": repr(tle.eccentricity), "INCLINATION": repr(tle.inclination_deg),
        "RA_OF_ASC_NODE": repr(tle.raan_deg), "ARG_OF_PERICENTER": repr(tle.argp_deg),
        "MEAN_ANOMALY": repr(tle.mean_anomaly_deg), "EPHEMERIS_TYPE": str(tle.ephemeris_type),
        "CLASSIFICATION_TYPE": tle.classification, "NORAD_CAT_ID": str(tle.satnum),
        "ELEMENT_SET_NO": str(tle.element_number), "REV_AT_EPOCH": str(tle.rev_number),
        "BSTAR": repr(tle.bstar), "MEAN_MOTION_DOT": repr(tle.mean_motion_dot),
        "MEAN_MOTION_DDOT": repr(tle.mean_motion_ddot),
    }


def omm_to_tle(fields: dict, *, source: str = "<omm>", index: int | None = None) -> TLE:
    """A TLE record from OMM keywords; raises TLEError naming the entry and the missing or bad keyword."""
    where = dict(source=source if index is None else f"{source}, entry {index + 1}")
    missing = [k for k in _REQUIRED if fields.get(k) in (None, "")]
    if missing:
        raise TLEError(f"missing OMM keyword(s) {', '.join(missing)}", **where)
    try:
        epoch = dt.datetime.fromisoformat(str(fields["EPOCH"]).rstrip("Z"))
    except ValueError:
        raise TLEError(f"EPOCH {fields['EPOCH']!r} is not an ISO time", **where) from None
    try:
        object_id = str(fields.get("OBJECT_ID") or "")
        day0 = dt.datetime(epoch.year, 1, 1)
        draft = TLE(
            satnum=int(fields["NORAD_CAT_ID"]), epoch_year=epoch.year,
            epoch_day=1.0 + (epoch - day0) / dt.timedelta(days=1),
            inclination_deg=float(fields["INCLINATION"]), raan_deg=float(fields["RA_OF_ASC_NODE"]),
            eccentricity=float(fields["ECCENTRICITY"]), argp_deg=float(fields["ARG_OF_PERICENTER"]),
            mean_anomaly_deg=float(fields["MEAN_ANOMALY"]), mean_motion_rev_day=float(fields["MEAN_MOTION"]),
            mean_motion_dot=float(fields["MEAN_MOTION_DOT"]), mean_motion_ddot=float(fields["MEAN_MOTION_DDOT"]),
            bstar=float(fields["BSTAR"]), name=str(fields.get("OBJECT_NAME") or "").strip(),
            classification=str(fields.get("CLASSIFICATION_TYPE") or "U").strip() or "U",
            intl_designator=object_id[2:].replace("-", "") if object_id else "",
            ephemeris_type=int(fields.get("EPHEMERIS_TYPE") or 0), element_number=int(fields.get("ELEMENT_SET_NO") or 0),
            rev_number=int(fields.get("REV_AT_EPOCH") or 0))
    except ValueError as err:
        raise TLEError(f"bad OMM value: {err}", **where) from None
    for key, value in (("ECCENTRICITY", draft.eccentricity), ("MEAN_MOTION", draft.mean_motion_rev_day)):
        if not math.isfinite(value) or (key == "ECCENTRICITY" and not 0 <= value < 1) or \
                (key == "MEAN_MOTION" and not value > 0):
            raise TLEError(f"{key} {value} is out of range", **where)
    # Same fields and the same checks as a TLE: write the lines and read them back.
    try:
        return parse_tle(*format_tle(draft), draft.name, source=where["source"])
    except ValueError as err:
        raise TLEError(f"OMM values do not form a valid element set: {err}", **where) from None


def _entries(path: Path):
    suffix = path.suffix.lower()
    if suffix == ".json":
        data = json.loads(path.read_text())
        return [data] if isinstance(data, dict) else list(data)
    if suffix == ".csv":
        with path.open(newline="") as f:
            return list(_sgp4_omm.parse_csv(f))
    if suffix == ".xml":
        with path.open("rb") as f:
            return list(_sgp4_omm.parse_xml(f))
    raise ValueError(f"unknown OMM file type {path.suffix!r} (use .xml, .json or .csv)")


def read_omm(path, *, on_error: str = "raise") -> tuple[list[TLE], list[TLEError]]:
    """TLE records of every entry of an OMM file; on_error="skip" returns the bad ones' errors."""
    path = Path(path)
    try:
        entries = _entries(path)
    except (json.JSONDecodeError, ET.ParseError, AttributeError) as err:
        raise TLEError(f"not a readable OMM file: {err}", source=str(path)) from None
    records, errors = [], []
    for i, fields in enumerate(entries):
        try:
            records.append(omm_to_tle(fields, source=str(path), index=i))
        except TLEError as err:
            if on_error == "raise":
                raise
            errors.append(err)
    return records, errors


def write_omm(tles, path) -> Path:
    """Write TLE records as OMM; the format follows the suffix (.xml, .json or .csv)."""
    path = Path(path)
    rows = [tle_to_omm(t) for t in tles]
    suffix = path.suffix.lower()
    if suffix == ".json":
        path.write_text(json.dumps(rows, indent=1))
    elif suffix == ".csv":
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=KEYS)
            writer.writeheader()
            writer.writerows(rows)
    elif suffix == ".xml":
        ndm = ET.Element("ndm")
        for row in rows:
            omm = ET.SubElement(ndm, "omm", id="CCSDS_OMM_VERS", version="2.0")
            segment = ET.SubElement(ET.SubElement(omm, "body"), "segment")
            groups = [(ET.SubElement(segment, "metadata"), METADATA)]
            data = ET.SubElement(segment, "data")
            groups += [(ET.SubElement(data, "meanElements"), MEAN_ELEMENTS),
                       (ET.SubElement(data, "tleParameters"), TLE_PARAMETERS)]
            for parent, keys in groups:
                for key in keys:
                    ET.SubElement(parent, key).text = row[key]
        ET.indent(ndm)
        path.write_bytes(ET.tostring(ndm, xml_declaration=True, encoding="UTF-8"))
    else:
        raise ValueError(f"unknown OMM file type {path.suffix!r} (use .xml, .json or .csv)")
    return path
