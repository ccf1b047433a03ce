"""The result store of a study: one row per run, in CSV and Parquet, written as runs finish.

Files in the study's output folder:
  runs.csv      appended (and flushed) one row at a time as each run finishes;
                this is the store of record: a study that is interrupted keeps
                every row written, and a resumed study skips their run keys
  runs.parquet  the same rows, rewritten from all rows (atomically, through a
                temporary file) at most once per `parquet_interval` s while the
                study runs and always at its end
  study.json    what produced the rows: the study file's text, the package's
                SHA-256, the columns and their units

Columns: run_key, run_index, sample, the varied parameters ("comp.var", in the
FMU variable's unit), the figures (units in study.json), status ("ok" or
"failed"), message (one line, empty when ok), wall_time (s, in the worker) and
worker (host:pid).
"""
import csv
import io
import json
import os
import time
from pathlib import Path

from ..orchestrator.errors import OutputError
from ..orchestrator.outputs import refuse_unless_regular, replace_with

LEAD = ["run_key", "run_index", "sample"]
TAIL = ["status", "message", "wall_time", "worker"]


class StoreError(Exception):
    """An output folder that holds the results of a different study."""

    exit_code = 2


#: a cell starting with one of these is a formula to a spreadsheet (OWASP, CSV injection)
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def inert_cell(text):
    """`text` as a spreadsheet shows it and never evaluates it: a leading ' before a formula
    start.  Numbers are written by repr and never pass here, so -1.5 stays a number."""
    return "'" + text if text.startswith(FORMULA_START) else text


def _parse(text, kind):
    if kind == "str":
        return text
    if text == "":
        return None
    if kind == "int":
        return int(text)
    if kind == "bool":
        return text == "True"
    try:
        return float(text)
    except ValueError:
        return text


class ResultStore:
    """Rows of one study in `folder`; `columns` fixes the CSV header.

    types: {column: "int" | "float" | "bool" | "str"} to read rows back typed.
    """

    def __init__(self, folder, parameters, figures, types, meta=None, parquet_interval=2.0):
        self.folder = Path(folder)
        self.csv_path = self.folder / "runs.csv"
        self.parquet_path = self.folder / "runs.parquet"
        self.meta_path = self.folder / "study.json"
        self.columns = LEAD + list(parameters) + list(figures) + TAIL
        self.types = {"run_key": "str", "run_index": "int", "sample": "int", "status": "str",
                      "message": "str", "wall_time": "float", "worker": "str"}
        self.types.update({f: "float" for f in figures})
        self.types.update(types)
        self.meta = dict(meta or {})
        self.parquet_interval = parquet_interval
        self.rows = {}              # run_key -> row dict (typed)
        self._file = None
        self._writer = None
        self._last_parquet = 0.0
        self.recovered = 0          # malformed trailing lines dropped on open

    # ------------------------------------------------------------------ open
    def open(self, retry_failed=False):
        """Read the rows already there (resume), then open the CSV for appending.

        Returns the set of run keys already done.  With retry_failed, failed rows
        are dropped (and rerun by the caller).  A partly written last line (a
        study killed mid-write) is dropped.
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        for path in (self.csv_path, self.parquet_path, self.meta_path):
            refuse_unless_regular(path, "study output")
        rewrite = False
        if self.csv_path.exists() and self.csv_path.stat().st_size > 0:
            text = self.csv_path.read_bytes().decode("utf-8", "replace")
            if not text.endswith("\n"):          # killed mid-write: drop the partial line
                text = text[:text.rfind("\n") + 1]
                self.recovered += 1
                rewrite = True
            reader = csv.reader(text.splitlines())
            header = next(reader, None)
            if header is not None and header != self.header():
                raise StoreError(
                    f"{self.csv_path}: holds the results of a study with other columns "
                    f"({', '.join(header)}); choose another --out folder or remove it")
            for line in reader:
                if len(line) != len(self.columns) or \
                        line[self.columns.index("status")] not in ("ok", "failed"):
                    self.recovered += 1
                    rewrite = True
                    continue
                try:
                    row = {c: _parse(v, self.types.get(c, "float"))
                           for c, v in zip(self.columns, line)}
                except ValueError:
                    self.recovered += 1
                    rewrite = True
                    continue
                if row["run_key"] in self.rows:
                    rewrite = True
                self.rows[row["run_key"]] = row
        if retry_failed:
            failed = [k for k, r in self.rows.items() if r["status"] != "ok"]
            for k in failed:
                del self.rows[k]
            rewrite = rewrite or bool(failed)
        if rewrite or not self.csv_path.exists() or self.csv_path.stat().st_size == 0:
            self._rewrite_csv()
        try:        # never through a link planted at runs.csv (refused above, and O_NOFOLLOW)
            fd = os.open(self.csv_path, os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW)
        except OSError as exc:
            raise OutputError(f"study output {self.csv_path}: cannot be written "
                              f"({exc.strerror or exc})") from None
        self._file = os.fdopen(fd, "a", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self.meta["columns"] = self.columns
        text = json.dumps(self.meta, indent=2, default=str) + "\n"
        replace_with(self.meta_path, lambda f: f.write(text.encode("utf-8")), "study output")
        return set(self.rows)

    def _rewrite_csv(self):
        def write(f):
            fh = io.TextIOWrapper(f, encoding="utf-8", newline="")
            w = csv.writer(fh)
            w.writerow(self.header())
            for row in self.rows.values():
                w.writerow([self._text(row.get(c)) for c in self.columns])
            fh.flush()
            fh.detach()
        replace_with(self.csv_path, write, "study output")

    def header(self):
        """The CSV header: the columns, none of them a spreadsheet formula."""
        return [inert_cell(c) for c in self.columns]

    @staticmethod
    def _text(v):
        if v is None:
            return ""
        if isinstance(v, float):
            return repr(v)          # shortest text that reads back to the same float
        if isinstance(v, str):
            return inert_cell(v.replace("\r", " ").replace("\n", " "))
        return str(v)

    # ------------------------------------------------------------------ write
    def add(self, row):
        """Append one finished run (a dict over the columns) and flush it to disk."""
        self.rows[row["run_key"]] = row
        try:
            self._writer.writerow([self._text(row.get(c)) for c in self.columns])
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:       # a full disk: the rows stored so far stay as they were
            raise OutputError(f"study output {self.csv_path}: cannot be written "
                              f"({exc.strerror or exc})") from None
        if time.monotonic() - self._last_parquet >= self.parquet_interval:
            self.write_parquet()

    def write_parquet(self):
        """Rewrite runs.parquet from every row (atomic replace)."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        arrays = []
        rows = sorted(self.rows.values(), key=lambda r: r["run_index"])
        pa_types = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}
        fields = []
        for c in self.columns:
            t = pa_types.get(self.types.get(c, "float"), pa.float64())
            vals = [r.get(c) for r in rows]
            if t == pa.float64():
                vals = [None if v is None else float(v) for v in vals]
            arrays.append(pa.array(vals, type=t))
            fields.append(pa.field(c, t))
        meta = {"study": json.dumps({k: v for k, v in self.meta.items() if k != "study_text"},
                                    default=str)}
        table = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
        replace_with(self.parquet_path, lambda f: pq.write_table(table, f), "study output")
        self._last_parquet = time.monotonic()

    def close(self):
        if self._file is not None:
            self._file.close()
            self._file = None
        self.write_parquet()


def read_rows(folder):
    """The rows of a study's runs.csv as a list of {column: text} dicts."""
    with open(Path(folder) / "runs.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
