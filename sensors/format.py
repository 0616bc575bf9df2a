"""Byte layout of the IMU logger SD-card format, version 1 (docs/sd-card-format.md).

numpy structured dtypes for the 512-byte header sector and data block, so a
whole file is parsed with one ``np.frombuffer`` view.
"""

from __future__ import annotations

import re

import numpy as np

SECTOR = 512
MAGIC = b"IMUL"
FORMAT_VERSION = 1
RECORDS_PER_BLOCK = 35
N_FIELDS = 7  # ax, ay, az, gx, gy, gz, temperature
NOMINAL_RATE_HZ = 1000
DEFAULT_FILE_MAX_BYTES = 64 * 1024 * 1024

FLAG_FIFO_OVERFLOW = 1
FLAG_ACC_SATURATED = 2
FLAG_GYRO_SATURATED = 4
KNOWN_FLAGS = FLAG_FIFO_OVERFLOW | FLAG_ACC_SATURATED | FLAG_GYRO_SATURATED

#: sensible default scales (accelerometer +-16 g, gyroscope +-2000 deg/s, temperature 1/256 degC)
DEFAULT_ACC_SCALE = float(np.float32(16 * 9.80665 / 32768))
DEFAULT_GYRO_SCALE = float(np.float32(2000 * np.pi / 180 / 32768))
DEFAULT_TEMP_SCALE = float(np.float32(1 / 256))
DEFAULT_TEMP_OFFSET = 25.0

HEADER_DTYPE = np.dtype(
    [
        ("magic", "S4"),
        ("version", "<u2"),
        ("sensor_id", "<u2"),
        ("sample_rate_hz", "<u4"),
        ("file_number", "<u4"),
        ("start_beacon_us", "<u8"),
        ("first_sample", "<u8"),
        ("acc_scale", "<f4"),
        ("gyro_scale", "<f4"),
        ("temp_scale", "<f4"),
        ("temp_offset", "<f4"),
        ("firmware", "S32"),
        ("reserved", "V428"),
        ("crc", "<u4"),
    ]
)

BLOCK_DTYPE = np.dtype(
    [
        ("first_sample", "<u8"),
        ("n", "<u2"),
        ("flags", "<u2"),
        ("records", "<i2", (RECORDS_PER_BLOCK, N_FIELDS)),
        ("reserved", "V6"),
        ("crc", "<u4"),
    ]
)

assert HEADER_DTYPE.itemsize == SECTOR and BLOCK_DTYPE.itemsize == SECTOR


def _field_offsets(dtype: np.dtype) -> dict[str, int]:
    """Byte offset of every field of a structured dtype, in field order."""
    fields, names = dtype.fields, dtype.names
    if fields is None or names is None:
        raise TypeError(f"not a structured dtype: {dtype}")
    return {name: fields[name][1] for name in names}


#: byte offsets of header fields, for fault reports
HEADER_OFFSETS = _field_offsets(HEADER_DTYPE)

FILE_NAME_RE = re.compile(r"^LOG(\d{5})\.BIN$", re.IGNORECASE)
CARD_DIR_RE = re.compile(r"^S(\d{2})$")


def file_name(number: int) -> str:
    """Name of data file ``number`` on a card, e.g. ``LOG00003.BIN``."""
    return f"LOG{number:05d}.BIN"


def card_dir_name(sensor_id: int) -> str:
    """Folder name of the card of ``sensor_id``, e.g. ``S03``."""
    return f"S{sensor_id:02d}"
