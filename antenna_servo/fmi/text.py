"""Text from files and FMUs made safe to print: one line, no terminal control, bounded length.

Names in an SSD, attribute values and the messages an FMU logs reach error lines and warnings.
Printed raw, a newline there forges an `error:` line of its own and an ANSI escape clears the
screen or sets the window title.  `one_line` is applied to every message the host programs
print (`say`) and to every HostError's text, so a one-line error stays one line:

* control characters (C0, DEL, C1), line and paragraph separators and the bidirectional
  overrides are shown escaped, as Python writes them: `\\n`, `\\x1b`, `\\u202e`;
* a run of more than MAX_WORD characters without a space (a 100 kB attribute) is cut to its
  start and end with the count of what was left out, and the whole line to MAX_LINE.
"""
import re
import sys

MAX_WORD = 200
MAX_LINE = 4000
_KEEP_HEAD, _KEEP_TAIL = 120, 40

_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")
_LONG_WORD = re.compile(r"\S{%d,}" % (MAX_WORD + 1))
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(m):
    c = m.group(0)
    return _NAMED.get(c) or (f"\\x{ord(c):02x}" if ord(c) < 0x100 else f"\\u{ord(c):04x}")


def _cut(text, head, tail):
    return f"{text[:head]}... [{len(text) - head - tail} characters cut] ...{text[-tail:]}"


def one_line(text):
    """`text` as one printable line of bounded length (module docstring)."""
    text = _UNSAFE.sub(_escape, str(text))
    text = _LONG_WORD.sub(lambda m: _cut(m.group(0), _KEEP_HEAD, _KEEP_TAIL), text)
    if len(text) > MAX_LINE:
        text = _cut(text, MAX_LINE - 1000, 900)
    return text


def say(kind, text, file=None):
    """Print `kind: text` on stderr (or `file`) as one safe line: the one place the host
    programs print their errors, warnings and the FMUs' messages."""
    from .archive import public     # name a package's member, not its cached copy
    print(f"{kind}: {one_line(public(str(text)))}", file=file or sys.stderr)
