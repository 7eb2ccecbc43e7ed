"""Reading ``.npz`` archives that may be damaged or forged (motion files, cache splits,
AMASS and GTA samples).

`read_npz` opens the zip itself and reads the named members eagerly, each inside one
``try``: the zip's sizes are checked against the file size, each ``.npy`` header's shape and
dtype against the member's size *before* anything is allocated, and a bad CRC, a truncated
member, an encrypted or unsupported entry, a pickled (object) array or a structured dtype
raise the caller's error class naming the file and the member. Nothing is unpickled.
"""

from __future__ import annotations

import math
import os
import struct
import tokenize
import zipfile
import zlib
from pathlib import Path

import numpy as np

MAX_DEFLATE_RATIO = 64  # a compressed member may expand to at most this × its stored size
MAX_DIM = 1 << 40  # no axis of a stored array is longer
MAX_NDIM = 8

_READ_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    OSError,
    ValueError,
    NotImplementedError,
    RuntimeError,
    OverflowError,
    struct.error,
    KeyError,
    IndexError,
    TypeError,
    SyntaxError,  # numpy parses the .npy header with tokenize and ast.literal_eval
    tokenize.TokenError,
    RecursionError,
)


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, archive: int, where: str, error):
    if info.flag_bits & 0x1:
        raise error(f"{where}: the member is encrypted")
    if info.compress_size > archive:
        raise error(
            f"{where}: the zip says {info.compress_size} stored bytes, the file has {archive}"
        )
    if info.compress_type == zipfile.ZIP_STORED:
        if info.file_size != info.compress_size:
            raise error(f"{where}: stored member of {info.compress_size} bytes claims "
                        f"{info.file_size}")  # fmt: skip
    elif info.compress_type == zipfile.ZIP_DEFLATED:
        if info.file_size > MAX_DEFLATE_RATIO * max(info.compress_size, 1):
            raise error(f"{where}: compressed member would expand {info.compress_size} bytes to "
                        f"{info.file_size} (more than {MAX_DEFLATE_RATIO}×)")  # fmt: skip
    else:
        raise error(f"{where}: compression method {info.compress_type} (expected stored or "
                    "deflated)")  # fmt: skip
    with zf.open(info) as fp:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fp)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fp)
        else:
            raise error(f"{where}: .npy format version {version}, expected 1.0 or 2.0")
        if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
            raise error(f"{where}: dtype {dtype} (expected plain numbers or strings, no objects)")
        if len(shape) > MAX_NDIM or any(not 0 <= d <= MAX_DIM for d in shape):
            raise error(f"{where}: implausible array shape {shape}")
        count = math.prod(shape)
        if dtype.itemsize == 0 and count:
            raise error(f"{where}: dtype {dtype} has no size")
        nbytes = count * dtype.itemsize
        held = info.file_size - fp.tell()
        if nbytes != held:
            raise error(f"{where}: the header promises {nbytes} bytes of {dtype} {shape}, "
                        f"the member holds {held}")  # fmt: skip
        buffer = bytearray(nbytes)
        view = memoryview(buffer)
        got = 0
        while got < nbytes:
            n = fp.readinto(view[got:])
            if not n:
                raise error(f"{where}: truncated member ({got} of {nbytes} bytes)")
            got += n
        if fp.read(1):
            raise error(f"{where}: data after the array")
    array = np.frombuffer(buffer, dtype=dtype, count=count) if count else np.empty(0, dtype)
    return array.reshape(shape, order="F" if fortran else "C")


def read_npz(
    path: str | os.PathLike,
    error: type[Exception],
    required: tuple[str, ...],
    optional: tuple[str, ...] = (),
    what: str = ".npz file",
) -> dict[str, np.ndarray]:
    """The ``required`` members (and those of ``optional`` present) of an ``.npz``, read
    eagerly and checked as the module says; ``error`` names ``path`` and the member."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    if path.is_dir():
        raise error(f"{path}: is a folder, expected a {what}")
    try:
        with zipfile.ZipFile(path) as zf:
            members: dict[str, zipfile.ZipInfo] = {}
            for info in zf.infolist():
                key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                members.setdefault(key, info)
            missing = [k for k in required if k not in members]
            if missing:
                raise error(f"{path}: missing field(s) {', '.join(missing)}; expected "
                            f"{', '.join(required)}")  # fmt: skip
            wanted = [*required, *(k for k in optional if k in members)]
            return {
                k: _read_member(zf, members[k], size, f"{path}: field {k!r}", error) for k in wanted
            }
    except error:
        raise
    except _READ_ERRORS as exc:
        raise error(f"{path}: not a readable {what} ({type(exc).__name__}: {exc})") from None
