"""Tables read from files by every host program: CSV columns with units, and port maps.

`read_csv_columns` reads a data table (a stimulus file, a result file read back, a measured
flow curve): a header `time [s],name [unit],...` and rows of finite numbers.  `read_port_map`
reads a table of "SSD connector" = "FMU variable" names (JSON or TOML) for a block whose ports
are named differently.  Errors name the file, row and column (exit codes: errors.py).
"""
import csv
import math
import re
from pathlib import Path

import numpy as np

from .errors import CorruptFileError, StimulusError
from .files import require_file
from .units import ascii_name


#: a stimulus CSV file may be at most this large
MAX_CSV_BYTES = 256 << 20
_NEEDS_QUOTES = re.compile(r'[,"\r\n]')


def csv_line(fields):
    """One CSV line per RFC 4180: a field with a comma, a quote, CR or LF is quoted (its quotes
    doubled), so a name with a newline stays one header cell; ends with "\\n"."""
    return ",".join('"' + f.replace('"', '""') + '"' if _NEEDS_QUOTES.search(f) else f
                    for f in map(str, fields)) + "\n"


def read_csv_columns(path):
    """(header names, units or None per column, float array rows) of a CSV stimulus file.

    Strict: UTF-8 text; a header row whose first column is `time` (optionally `time [s]`) and
    whose names are non-empty and distinct (units in typographic spellings, `in³/s`, `ft·lbf`,
    are returned in the FMUs' ASCII, `in3/s`, `ft.lbf`: units.ascii_name); then rows of as many numbers, finite, with time
    non-decreasing; `#` lines are comments.  Messages name the row and column, never quote the
    file's content (it may not be a CSV at all).
    """
    path = Path(path)
    require_file(path)
    try:
        if path.stat().st_size > MAX_CSV_BYTES:
            raise StimulusError(f"{path}: larger than {MAX_CSV_BYTES >> 20} MiB")
        with open(path, newline="", encoding="utf-8") as f:
            rows = [(i, r) for i, r in enumerate(csv.reader(f), 1)
                    if r and not r[0].lstrip().startswith("#")]
    except UnicodeDecodeError:
        raise StimulusError(f"{path}: not a UTF-8 text file") from None
    except csv.Error as exc:
        raise StimulusError(f"{path}: not a valid CSV file ({exc})") from None
    except OSError as exc:
        raise StimulusError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if len(rows) < 2:
        raise StimulusError(f"{path}: needs a header row and at least one data row")
    names, units = [], []
    for h in rows[0][1]:
        m = re.match(r"^\s*([^\[\]]+?)\s*(?:\[([^\[\]]*)\])?\s*$", h)
        if not m:
            raise StimulusError(f"{path}: header column {len(names) + 1} is not a name "
                                "(optionally followed by [unit])")
        names.append(m.group(1))
        units.append(ascii_name(m.group(2)) if m.group(2) else None)     # in³/s is in3/s
    if names[0] != "time" or units[0] not in (None, "s"):
        raise StimulusError(f"{path}: the first column must be 'time' (in s)")
    if len(set(names)) != len(names):
        raise StimulusError(f"{path}: the header repeats a column name")
    data = np.empty((len(rows) - 1, len(names)))
    for k, (line, r) in enumerate(rows[1:]):
        if len(r) != len(names):
            raise StimulusError(f"{path}: row {line} has {len(r)} columns, the header {len(names)}")
        for j, x in enumerate(r):
            try:
                v = float(x)
            except ValueError:
                raise StimulusError(f"{path}: row {line}, column '{names[j]}': not a number") from None
            if not math.isfinite(v):
                raise StimulusError(f"{path}: row {line}, column '{names[j]}': not finite")
            data[k, j] = v
    if np.any(np.diff(data[:, 0]) < 0):
        raise StimulusError(f"{path}: time (first column) must be non-decreasing")
    return names, units, data


def read_port_map(path):
    """{SSD connector: FMU variable} from a JSON or TOML file of "old" = "new" pairs."""
    import json        # here, not at the top: loading a system should not pay for them
    import tomllib
    path = Path(path)
    require_file(path, "--port-map")
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (ValueError, UnicodeDecodeError) as exc:
        raise CorruptFileError(f"{path}: not a valid port map ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str) and v
                                             for k, v in data.items()):
        raise CorruptFileError(f"{path}: a port map is a table of \"SSD connector\" = \"FMU variable\"")
    return data
