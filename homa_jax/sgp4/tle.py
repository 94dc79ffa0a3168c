"""Two-line element sets: a strict reader, a writer with checksums, and a record built from mean elements.

The reader follows the column layout of the NORAD/Space-Track format (Hoots & Roehrich 1980, Spacetrack
Report No. 3; CelesTrak's "NORAD Two-Line Element Set Format"). It is strict on purpose: every field
must match its column pattern, digits in a number must be contiguous (spaces only in front), and the
modulo-10 checksum must hold. A corrupted character then gives a `TLEError` naming the source, line,
field and columns, never a different satellite: the checksum catches every changed digit and every
added or removed minus sign, and the patterns catch what the checksum cannot see (a zero turned into a
space or a letter inside a number). Accepted spellings beyond the usual one: Alpha-5 catalogue numbers
(A0000 = 100000 ... Z9999 = 339999), explicit '+' signs on the drag terms (as printed in the HOMA
paper's Table 3), zero-padded angles ("086.4507"), and blank optional fields (international designator,
ephemeris type, element number) as in the old test sets. Notes after column 69, after a blank (Vallado's
SGP4-VER.TLE puts each case's start, stop and step times there), are ignored with a warning from
`hj.sgp4.load` and kept in `TLE.trailing`; `strict=True` refuses them.
"""
from __future__ import annotations

import datetime as _dt
import math
import re
from dataclasses import dataclass, field, fields

from sgp4.alpha5 import from_alpha5, to_alpha5

TLE_LINE_LENGTH = 69


class TLEError(ValueError):
    """A TLE that cannot be read; the message names where (source, line number, field, columns)."""

    def __init__(self, message: str, *, source: str = "<string>", lineno: int | None = None,
                 field_name: str | None = None):
        where = source if lineno is None else f"{source}, line {lineno}"
        super().__init__(f"{where}: {message}")
        self.source, self.lineno, self.field_name, self.reason = source, lineno, field_name, message


@dataclass(frozen=True)
class TLE:
    """One element set, with the fields as the format defines them (units in the names).

    `mean_motion_dot` is the first derivative of the mean motion divided by two (rev/day^2), and
    `mean_motion_ddot` the second derivative divided by six (rev/day^3), exactly as printed; `bstar` is
    in 1/Earth radii. `epoch_year` has four digits (two-digit years 57-99 are 1957-1999, 00-56 are
    2000-2056). The mean elements are SGP4's (Kozai) mean elements, not osculating ones."""
    satnum: int
    epoch_year: int
    epoch_day: float
    inclination_deg: float
    raan_deg: float
    eccentricity: float
    argp_deg: float
    mean_anomaly_deg: float
    mean_motion_rev_day: float
    mean_motion_dot: float = 0.0
    mean_motion_ddot: float = 0.0
    bstar: float = 0.0
    name: str = ""
    classification: str = "U"
    intl_designator: str = ""
    ephemeris_type: int = 0
    element_number: int = 999
    rev_number: int = 0
    lines: tuple[str, str] | None = field(default=None, compare=False)
    trailing: tuple[str, str] = field(default=("", ""), compare=False)  # text after column 69, ignored

    def epoch_jd(self) -> tuple[float, float]:
        """Epoch as a two-part UTC Julian date (midnight, fraction of day)."""
        day_whole = math.floor(self.epoch_day)
        fraction = self.epoch_day - day_whole
        printed = round(fraction, 8)  # a parsed epoch has 8 decimals: take them exactly, not via the sum
        if abs(printed - fraction) < 1e-10:
            fraction = printed
        return _jan0_jd(self.epoch_year) + day_whole, fraction

    def epoch_iso(self) -> str:
        """Epoch as a UTC ISO 8601 string with microseconds."""
        jd1, jd2 = self.epoch_jd()
        when = _dt.datetime(2000, 1, 1) + _dt.timedelta(days=(jd1 - 2451544.5) + jd2)
        return when.strftime("%Y-%m-%dT%H:%M:%S.%fZ")

    def orbit_fields(self) -> tuple:
        """Everything that defines the satellite's orbit and identity (not name, classification, designator)."""
        skip = {"name", "classification", "intl_designator", "lines"}
        return tuple(getattr(self, f.name) for f in fields(self) if f.name not in skip)

    def to_lines(self, *, signed: bool = False) -> tuple[str, str]:
        """The two lines with checksums; `signed=True` writes '+' on positive drag terms (HOMA's spelling)."""
        return format_tle(self, signed=signed)

    def to_text(self, *, signed: bool = False) -> str:
        l1, l2 = self.to_lines(signed=signed)
        return (f"{self.name}\n" if self.name else "") + f"{l1}\n{l2}\n"


def _jan0_jd(year: int) -> float:
    """Julian date of 'day 0' (December 31, 0h) of `year`, so that day 1.0 is January 1, 0h."""
    y = year - 1
    return 1721424.5 + 365 * y + y // 4 - y // 100 + y // 400


def checksum(line: str) -> int:
    """Modulo-10 checksum of the first 68 columns: digits count their value, each '-' counts one."""
    body = line[:68]
    return (sum(d * body.count(str(d)) for d in range(1, 10)) + body.count("-")) % 10  # str.count: C speed


# ---------------------------------------------------------------------------------------------------
# Reading

_INT = r" *\d+"            # right-justified integer, digits contiguous
_DEC4 = r" *\d+\.\d{4}"     # angles: "  9.4958", "086.4507"
_LINE1 = [  # (field, first column, last column, pattern), columns 1-based inclusive as in the format
    ("line number", 1, 1, r"1"),
    ("catalogue number", 3, 7, r" *\d+|[A-HJ-NP-Z]\d{4}"),
    ("classification", 8, 8, r"[UCS ]"),
    ("international designator", 10, 17, r"\d{5}[A-Z]{1,3} *| {8}"),
    ("epoch", 19, 32, r"\d{2}(?:\d{3}| \d{2}|  \d)\.\d{8}"),
    ("mean motion derivative", 34, 43, r"[ +-]\.\d{8}"),
    ("mean motion second derivative", 45, 52, r"[ +-]\d{5}[+-]\d"),
    ("bstar", 54, 61, r"[ +-]\d{5}[+-]\d"),
    ("ephemeris type", 63, 63, r"[\d ]"),
    ("element number", 65, 68, r" *\d*"),
    ("checksum", 69, 69, r"\d"),
]
_LINE2 = [
    ("line number", 1, 1, r"2"),
    ("catalogue number", 3, 7, r" *\d+|[A-HJ-NP-Z]\d{4}"),
    ("inclination", 9, 16, _DEC4),
    ("right ascension of the ascending node", 18, 25, _DEC4),
    ("eccentricity", 27, 33, r"\d{7}"),
    ("argument of perigee", 35, 42, _DEC4),
    ("mean anomaly", 44, 51, _DEC4),
    ("mean motion", 53, 63, r" *\d+\.\d{8}"),
    ("revolution number", 64, 68, r" *\d*"),
    ("checksum", 69, 69, r"\d"),
]
_BLANK_COLUMNS = {1: (2, 9, 18, 33, 44, 53, 62, 64), 2: (2, 8, 17, 26, 34, 43, 52)}
_COMPILED = {n: [(f, a, b, re.compile(p)) for f, a, b, p in spec] for n, spec in ((1, _LINE1), (2, _LINE2))}


def _record(line: str) -> tuple[str, str]:
    """(the line without trailing whitespace and without notes after column 69, those notes): Vallado's
    SGP4-VER.TLE puts start, stop and step times there, which python-sgp4 ignores too."""
    line = line.rstrip()
    if len(line) > TLE_LINE_LENGTH and line[TLE_LINE_LENGTH] == " ":
        return line[:TLE_LINE_LENGTH], line[TLE_LINE_LENGTH:].strip()
    return line, ""


def _fields(line: str, number: int, source: str, lineno: int | None, verify_checksum: bool) -> dict:
    if not line.isascii():
        raise TLEError(f"line {number} contains non-ASCII characters: {line!r}", source=source, lineno=lineno)
    if len(line) != TLE_LINE_LENGTH:
        raise TLEError(f"line {number} has {len(line)} characters, a TLE line has {TLE_LINE_LENGTH}: {line!r}",
                       source=source, lineno=lineno)
    for col in _BLANK_COLUMNS[number]:
        if line[col - 1] != " ":
            raise TLEError(f"line {number}, column {col} must be blank, found {line[col - 1]!r}",
                           source=source, lineno=lineno)
    out = {}
    for name, a, b, pattern in _COMPILED[number]:
        text = line[a - 1:b]
        if not pattern.fullmatch(text):
            raise TLEError(f"line {number}, field '{name}' (columns {a}-{b}) reads {text!r}, which is not "
                           "valid there", source=source, lineno=lineno, field_name=name)
        out[name] = text
    if verify_checksum and checksum(line) != int(line[68]):
        raise TLEError(f"line {number} checksum is {line[68]}, the characters give {checksum(line)}",
                       source=source, lineno=lineno, field_name="checksum")
    return out


def _exponent_field(text: str) -> float:
    """' 23569-4' -> 0.23569e-4 (implied leading decimal point, one-digit exponent)."""
    return float(f"{text[0].strip()}0.{text[1:6]}e{text[6:]}")


def parse_tle(line1: str, line2: str, name: str = "", *, source: str = "<string>", lineno: int | None = None,
              verify_checksum: bool = True, strict: bool = False) -> TLE:
    """Read one element set from its two lines; raises TLEError.

    Trailing whitespace is ignored, and so are notes after column 69 (kept in `TLE.trailing`), unless
    `strict`, which refuses them. `lineno` is the file line number of line 1, used in messages."""
    (line1, note1), (line2, note2) = _record(line1), _record(line2)
    for number, note in ((1, note1), (2, note2)):
        if strict and note:
            raise TLEError(f"line {number} carries {note!r} after column {TLE_LINE_LENGTH} (strict=True)",
                           source=source, lineno=None if lineno is None else lineno + number - 1)
    f1 = _fields(line1, 1, source, lineno, verify_checksum)
    f2 = _fields(line2, 2, source, None if lineno is None else lineno + 1, verify_checksum)
    satnum = from_alpha5(f1["catalogue number"].strip())
    if from_alpha5(f2["catalogue number"].strip()) != satnum:
        raise TLEError(f"catalogue numbers differ between the lines: {f1['catalogue number']!r} in line 1, "
                       f"{f2['catalogue number']!r} in line 2", source=source, lineno=lineno,
                       field_name="catalogue number")
    yy, day = int(f1["epoch"][:2]), float(f1["epoch"][2:])
    year = yy + (1900 if yy >= 57 else 2000)
    days_in_year = 366 if (year % 4 == 0 and year % 100 != 0) or year % 400 == 0 else 365
    where2 = dict(source=source, lineno=None if lineno is None else lineno + 1)
    if not 1.0 <= day < days_in_year + 1:
        raise TLEError(f"epoch day {day} is outside 1 ... {days_in_year + 1} of {year}", source=source,
                       lineno=lineno, field_name="epoch")
    angles = {}
    for key, label, top in (("inclination_deg", "inclination", 180.0),
                            ("raan_deg", "right ascension of the ascending node", 360.0),
                            ("argp_deg", "argument of perigee", 360.0), ("mean_anomaly_deg", "mean anomaly", 360.0)):
        angles[key] = float(f2[label])
        if not angles[key] <= top:
            raise TLEError(f"{label} {angles[key]} deg is outside 0 ... {top}", field_name=label, **where2)
    n = float(f2["mean motion"])
    if not n > 0.0:
        raise TLEError("mean motion must be positive (rev/day), found 0", field_name="mean motion", **where2)
    designator = f1["international designator"].strip()
    return TLE(
        satnum=satnum, epoch_year=year, epoch_day=day, eccentricity=int(f2["eccentricity"]) / 1e7,
        mean_motion_rev_day=n, mean_motion_dot=float(f1["mean motion derivative"].replace(" ", "")),
        mean_motion_ddot=_exponent_field(f1["mean motion second derivative"]),
        bstar=_exponent_field(f1["bstar"]), name=name.strip(), classification=f1["classification"].strip() or "U",
        intl_designator=designator, ephemeris_type=int(f1["ephemeris type"].strip() or 0),
        element_number=int(f1["element number"].strip() or 0), rev_number=int(f2["revolution number"].strip() or 0),
        lines=(line1, line2), trailing=(note1, note2), **angles)


def read_tle_text(text: str, *, source: str = "<string>", verify_checksum: bool = True,
                  on_error: str = "raise", strict: bool = False) -> tuple[list[TLE], list[TLEError]]:
    """All element sets in a text of two-line or three-line entries (names optional, '0 NAME' accepted).

    Blank lines and lines starting with '#' are skipped. on_error="raise" stops at the first bad entry;
    on_error="skip" keeps reading and returns the errors next to the records, so nothing is dropped
    silently. `strict` as in `parse_tle`."""
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', not {on_error!r}")
    records, errors = [], []
    pending_name, i = "", 0
    lines = text.splitlines()
    while i < len(lines):
        raw = lines[i].rstrip()
        i += 1
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        if not raw.startswith("1 "):
            if raw.startswith("2 "):
                err = TLEError("line 2 of an element set without its line 1", source=source, lineno=i)
                if on_error == "raise":
                    raise err
                errors.append(err)
                continue
            pending_name = raw[2:] if raw.startswith("0 ") else raw
            continue
        try:
            if i >= len(lines):
                raise TLEError("line 1 of an element set is the last line of the text", source=source, lineno=i)
            records.append(parse_tle(raw, lines[i], pending_name, source=source, lineno=i,
                                     verify_checksum=verify_checksum, strict=strict))
            i += 1
        except TLEError as err:
            if on_error == "raise":
                raise
            errors.append(err)
            if i < len(lines) and lines[i].startswith("2 "):
                i += 1  # the bad entry's own line 2, so that it is not reported twice
        pending_name = ""
    return records, errors


# ---------------------------------------------------------------------------------------------------
# Writing

def _exponent_text(value: float, plus: str) -> str:
    """0.23569e-4 -> ' 23569-4': five-digit mantissa, one-digit exponent, sign column in front."""
    if value == 0.0:
        return f"{plus}00000-0" if plus == "+" else " 00000-0"
    sign = "-" if value < 0 else plus
    exponent = math.floor(math.log10(abs(value))) + 1
    mantissa = round(abs(value) / 10.0**exponent * 1e5)
    if mantissa >= 100000:
        mantissa, exponent = mantissa // 10, exponent + 1
    if exponent < -9:
        return f"{plus}00000-0" if plus == "+" else " 00000-0"  # below the field's resolution
    if exponent > 9:
        raise ValueError(f"{value} does not fit the TLE exponent field")
    return f"{sign}{mantissa:05d}{'-' if exponent < 0 else '+'}{abs(exponent)}"


def _angle_text(value: float, top: float, label: str) -> str:
    text = f"{value:8.4f}"
    if text.strip() == f"{top:.4f}" and top == 360.0:
        text = f"{0.0:8.4f}"
    if not 0.0 <= float(text) <= top:
        raise ValueError(f"{label} {value} deg is outside 0 ... {top}")
    return text


def format_tle(tle: TLE, *, signed: bool = False) -> tuple[str, str]:
    """Write the record's two lines with correct checksums (see TLE.to_lines)."""
    plus = "+" if signed else " "
    if not abs(tle.mean_motion_dot) < 1.0:
        raise ValueError(f"mean motion derivative {tle.mean_motion_dot} does not fit the field (|x| < 1)")
    day = round(tle.epoch_day, 8)
    yy = tle.epoch_year % 100
    ndot = ("-" if tle.mean_motion_dot < 0 else plus) + f"{abs(tle.mean_motion_dot):.8f}"[1:]  # " .00000099"
    line1 = (f"1 {to_alpha5(tle.satnum)}{tle.classification or 'U'} {tle.intl_designator:8s} "
             f"{yy:02d}{day:012.8f} {ndot} {_exponent_text(tle.mean_motion_ddot, plus)} "
             f"{_exponent_text(tle.bstar, plus)} {tle.ephemeris_type:1d} {tle.element_number % 10000:4d}")
    ecc = round(tle.eccentricity * 1e7)
    if not 0 <= ecc <= 9999999:
        raise ValueError(f"eccentricity {tle.eccentricity} is outside 0 ... 0.9999999")
    if not 0.0 < tle.mean_motion_rev_day < 100.0:
        raise ValueError(f"mean motion {tle.mean_motion_rev_day} rev/day is outside 0 ... 100")
    line2 = (f"2 {to_alpha5(tle.satnum)} {_angle_text(tle.inclination_deg, 180.0, 'inclination')} "
             f"{_angle_text(tle.raan_deg, 360.0, 'right ascension of the ascending node')} {ecc:07d} "
             f"{_angle_text(tle.argp_deg, 360.0, 'argument of perigee')} "
             f"{_angle_text(tle.mean_anomaly_deg, 360.0, 'mean anomaly')} {tle.mean_motion_rev_day:11.8f}"
             f"{tle.rev_number % 100000:5d}")
    return line1 + str(checksum(line1)), line2 + str(checksum(line2))


def from_mean_elements(*, satnum: int, epoch, inclination_deg: float, raan_deg: float, eccentricity: float,
                       argp_deg: float, mean_anomaly_deg: float, mean_motion_rev_day: float | None = None,
                       semi_major_axis_km: float | None = None, bstar: float = 0.0, mean_motion_dot: float = 0.0,
                       mean_motion_ddot: float = 0.0, name: str = "", classification: str = "U",
                       intl_designator: str = "", element_number: int = 999, rev_number: int = 0) -> TLE:
    """A TLE record from mean elements (the HOMA paper's manual TLE entry), round-tripped through its text.

    Give the mean motion (rev/day) or a semi-major axis (km), converted with WGS-72's mu as a two-body
    mean motion. `epoch` is a UTC ISO string, a datetime or a two-part Julian date. The returned record
    is the one its printed lines read back to (values rounded to the format's precision)."""
    from ..time import parse_epoch

    if (mean_motion_rev_day is None) == (semi_major_axis_km is None):
        raise ValueError("give exactly one of mean_motion_rev_day and semi_major_axis_km")
    if semi_major_axis_km is not None:
        if not semi_major_axis_km > 0:
            raise ValueError(f"semi_major_axis_km must be positive, got {semi_major_axis_km}")
        mu_wgs72 = 398600.8  # km^3/s^2, the WGS-72 value SGP4 uses (Hoots & Roehrich 1980)
        mean_motion_rev_day = math.sqrt(mu_wgs72 / semi_major_axis_km**3) * 86400.0 / (2.0 * math.pi)
    jd1, jd2 = parse_epoch(epoch)
    jd = jd1 + jd2
    year = _year_of_jd(jd)
    if not 1957 <= year <= 2056:
        raise ValueError(f"a TLE epoch must lie in 1957 ... 2056, got {year}")
    draft = TLE(satnum=int(satnum), epoch_year=year, epoch_day=(jd1 - _jan0_jd(year)) + jd2,
                inclination_deg=inclination_deg, raan_deg=raan_deg % 360.0, eccentricity=eccentricity,
                argp_deg=argp_deg % 360.0, mean_anomaly_deg=mean_anomaly_deg % 360.0,
                mean_motion_rev_day=mean_motion_rev_day, mean_motion_dot=mean_motion_dot,
                mean_motion_ddot=mean_motion_ddot, bstar=bstar, name=name, classification=classification,
                intl_designator=intl_designator, element_number=element_number, rev_number=rev_number)
    return parse_tle(*format_tle(draft), name)


def _year_of_jd(jd: float) -> int:
    year = int((jd - 1721424.5) / 365.2425) + 1
    while _jan0_jd(year + 1) <= jd:
        year += 1
    while _jan0_jd(year) > jd:
        year -= 1
    return year
