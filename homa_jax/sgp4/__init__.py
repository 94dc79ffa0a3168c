"""TLE, OMM and SGP4: the NumPy edge around python-sgp4 (not jitted, not differentiated).

    sats = hj.sgp4.load(hj.sgp4.SAMPLE_TLE)     # or a file of yours, load(line1, line2), an OMM, TLE text
    r, v = hj.sgp4.propagate(sats, minutes)     # TEME km, km/s, (n_sat, n_times, 3); minutes since each epoch
    x = hj.sgp4.states(sats, minutes, frame="gcrf")   # (n_sat, n_times, 6) for hj.propagate, hj.geodetic
"""
from importlib.resources import files as _files

from .omm import omm_to_tle as omm_to_tle, read_omm as read_omm, tle_to_omm as tle_to_omm
from .omm import write_omm as write_omm
from .satellites import ERROR_MESSAGES as ERROR_MESSAGES, SGP4Error as SGP4Error, Satellites as Satellites
from .satellites import absolute_times as absolute_times, load as load, osculating_elements as osculating_elements
from .satellites import propagate as propagate, propagate_with_codes as propagate_with_codes
from .satellites import satrec_from_tle as satrec_from_tle, states as states
from .teme import teme_to_gcrf as teme_to_gcrf, teme_to_gcrf_matrix as teme_to_gcrf_matrix
from .teme import teme_to_itrf as teme_to_itrf
from .tle import TLE as TLE, TLEError as TLEError, checksum as checksum, format_tle as format_tle
from .tle import from_mean_elements as from_mean_elements, parse_tle as parse_tle, read_tle_text as read_tle_text

SAMPLE_TLE = str(_files("homa_jax.sgp4") / "data" / "sample.tle")  # IRIDIUM 162 and three of Vallado's cases
