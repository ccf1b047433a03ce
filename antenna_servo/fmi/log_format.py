"""The FMI logger's printf-style message, formatted here in Python instead of by vsnprintf.

An FMU logs through a variadic C function, `logger(env, instance, status, category, message,
...)`, `message` being a printf format.  fmpy's native proxy hands that format to vsnprintf,
so an FMU whose message holds `%n` (a user's text logged as the format) makes the host write
through whatever pointer the arguments hold: the master crashed.  `logger_callback` makes
the callback itself: on x86-64 Linux a variadic caller passes its arguments exactly as it
would fixed ones (the integer ones in the free general registers then on the stack, the
floating ones in xmm0-7 then on the stack), so a fixed callback that declares those
registers and stack slots receives them, and `format_message` consumes them in the format's
order as va_arg would.  `%n` writes nothing (it is shown as it was written); `%s` reads the
string it points to, as printf would; long doubles are shown as `?`.
Elsewhere (`logger_callback` returns None) fmpy's proxy formats the messages.
"""
import ctypes
import platform
import re
import struct

_GPR = 1        # integer registers left after the five fixed arguments (r9)
_XMM = 8
_STACK = 16     # stack slots read (arguments beyond the registers): reading them is harmless
_SPEC = re.compile(rb"%([-+ #0]*)(\*|\d+)?(?:\.(\*|\d*))?(hh|h|ll|l|j|z|t|L|q)?"
                   rb"([diouxXeEfFgGaAcspn%])")


class _Arguments:
    """The variadic arguments, taken as va_arg takes them."""

    def __init__(self, gprs, xmms, stack):
        self.gprs, self.xmms, self.stack = list(gprs), list(xmms), list(stack)

    def _slot(self):
        return self.stack.pop(0) if self.stack else 0

    def integer(self):
        return (self.gprs.pop(0) if self.gprs else self._slot()) or 0

    def double(self):
        if self.xmms:
            return self.xmms.pop(0)
        return struct.unpack("<d", struct.pack("<Q", self._slot() & (2 ** 64 - 1)))[0]


def _signed(value, bits):
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >> (bits - 1) else value


def format_message(fmt, args):
    """The text of printf format `fmt` (bytes) with `args` (_Arguments); never writes."""
    out, pos = [], 0
    for m in _SPEC.finditer(fmt):
        out.append(fmt[pos:m.start()].decode("utf-8", "replace"))
        pos = m.end()
        flags, width, precision, length, conv = (g.decode() if g is not None else None
                                                 for g in m.groups())
        if conv == "%":
            out.append("%")
            continue
        if width == "*":
            width = str(_signed(args.integer(), 32))
        if precision == "*":
            precision = str(max(0, _signed(args.integer(), 32)))
        spec = "%" + flags + (width or "") + ("." + precision if precision is not None else "")
        bits = 64 if length in ("l", "ll", "j", "z", "t", "q") else 32
        if conv == "n":
            args.integer()                       # the pointer it would write through: unused
            out.append(m.group(0).decode())
        elif conv in "di":
            out.append((spec + "d") % _signed(args.integer(), bits))
        elif conv in "ouxX":
            v = args.integer() & ((1 << bits) - 1)
            out.append((spec + ("d" if conv == "u" else conv)) % v)
        elif conv == "c":
            out.append((spec + "c") % chr(args.integer() & 0xFF))
        elif conv == "p":
            out.append((spec + "s") % hex(args.integer()))
        elif conv == "s":
            p = args.integer()
            text = ctypes.string_at(p).decode("utf-8", "replace") if p else "(null)"
            out.append((spec + "s") % text)
        elif length == "L":
            out.append("?")                      # a long double: not in the registers read
        else:
            v = args.double()
            out.append(v.hex() if conv in "aA" else (spec + conv) % v)
    out.append(fmt[pos:].decode("utf-8", "replace"))
    return "".join(out)


def logger_callback(route):
    """A C logger (to be cast to the FMI logger type) that formats the message in Python and
    calls route(env, instance name bytes, status, category bytes, text bytes); None where the
    calling convention is not the one read here."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return None
    u = ctypes.c_uint64
    argtypes = ([ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                 ctypes.c_char_p] + [u] * _GPR + [ctypes.c_double] * _XMM + [u] * _STACK)

    def logger(env, instance, status, category, message, *rest):
        try:
            args = _Arguments(rest[:_GPR], rest[_GPR:_GPR + _XMM], rest[_GPR + _XMM:])
            text = format_message(message or b"", args)
        except Exception as exc:                 # never raise into the FMU's C code
            text = f"{(message or b'').decode('utf-8', 'replace')} (not formatted: {exc})"
        route(env, instance, status, category, text.encode("utf-8", "replace"))

    return ctypes.CFUNCTYPE(None, *argtypes)(logger)
