"""The parameters of a system: every component's parameters with the value a run would apply,
its unit, where the value comes from, its description and its source tag: [paper], [assumed],
[design] or [derived].  The tag of the binding that set the value (an ssv:Parameter's
description, e.g. the EL set's "[derived: ...]") comes before the one in the FMU's description
of the variable, which holds for its default."""
import csv
import io
import json
import re

_TAG = re.compile(r"\[(paper|assumed|design|derived)[^\]]*\]", re.IGNORECASE)


def _typed(v):
    """A variable's start value (text in the modelDescription) as its type."""
    if v.start is None:
        return None
    try:
        if v.type == "Real":
            return float(v.start)
        if v.type in ("Integer", "Enumeration"):
            return int(v.start)
        if v.type == "Boolean":
            return str(v.start).lower() in ("true", "1")
    except ValueError:
        pass
    return v.start


def rows(system, component=None):
    """[{component, name, value, unit, origin, tag, description}] in SSD order."""
    out = []
    for comp in system.components:
        if component is not None and comp != component:
            continue
        info = system.infos[comp]
        for v in info.variables.values():
            if v.causality != "parameter":
                continue
            full = f"{comp}.{v.name}"
            applied = system.parameters[comp].get(v.name, _typed(v))
            note = system.parameter_notes.get(full, "")
            tag = _TAG.search(note) or _TAG.search(v.description or "")
            out.append({"component": comp, "name": v.name, "value": applied, "unit": v.unit or "",
                        "origin": system.parameter_origins.get(full, "FMU default"),
                        "tag": tag.group(1).lower() if tag else "",
                        "description": " ".join(t for t in (v.description, note) if t)})
    return out


def _short_origin(origin):
    return re.sub(r"^.*/", "", str(origin))


def text(system, component=None, fmt="table"):
    """The listing as an aligned table, CSV or JSON."""
    data = rows(system, component)
    if fmt == "json":
        return json.dumps(data, indent=2, default=str)
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(data[0]) if data else ["component", "name"])
        w.writeheader()
        w.writerows(data)
        return buf.getvalue().rstrip("\n")
    cols = [(f"{r['component']}.{r['name']}",
             f"{r['value']:.10g}" if isinstance(r["value"], float) else f"{r['value']}", r["unit"],
             f"[{r['tag']}]" if r["tag"] else "", _short_origin(r["origin"]), r["description"])
            for r in data]
    head = ("parameter", "value", "unit", "tag", "from", "description")
    widths = [max([len(h)] + [len(c[i]) for c in cols]) for i, h in enumerate(head[:-1])]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head[:-1], widths)) + "  " + head[-1]]
    lines += ["  ".join(c[i].ljust(w) for i, w in enumerate(widths)) + "  " + c[-1] for c in cols]
    return "\n".join(lines)
