"""Which modules an FMU's Python side loads: the input of the portable runtime's pruning.

Run as a script by the build interpreter, isolated (`python -I runtime_trace.py DIR...`, each
DIR an extracted FMU): for every FMU it executes the native layer's adapter (fmi2_adapter.py)
as the library does, and drives it through its life: instantiation, initialization, steps with
moving inputs, a saved, serialized, restored state, termination, and a second instance whose
bad parameter is refused (the error and logging paths).  It prints one JSON object on stdout:
{"modules": {name: file or null}} of everything in sys.modules at the end.
"""
import json
import math
import sys
from pathlib import Path

ADAPTER = Path(__file__).resolve().with_name("fmi2_adapter.py")
SET_INIT, SET_STEP, REAL = 8, 16, 1


def adapter_namespace():
    namespace = {"__name__": "fmi2_adapter"}
    exec(compile(ADAPTER.read_text(), str(ADAPTER), "exec"), namespace)
    return namespace


def drive(namespace, resources, name):
    adapter = namespace["create"](resources, name, 0, [])
    inputs = [vr for vr, f in enumerate(adapter.flags) if f & SET_STEP and f & 7 == REAL]
    adapter.setup_experiment(0.0, None, None)
    adapter.enter_initialization_mode()
    adapter.exit_initialization_mode()
    t, h = 0.0, 1e-3
    for k in range(200):
        for i, vr in enumerate(inputs):
            adapter.values[vr] = 0.1 * math.sin((i + 1) * 7.0 * t)
        adapter.do_step(t, h)
        t += h
    status, state = adapter.get_state()
    status, data = adapter.serialize(state)
    status, back = adapter.deserialize(data)
    adapter.set_state(back)
    adapter.messages()
    adapter.terminate()
    # the refusal path: a non-finite fixed parameter at exit of initialization
    bad = namespace["create"](resources, name + "_bad", 0, [])
    params = [vr for vr, f in enumerate(bad.flags) if f & SET_INIT and not f & SET_STEP
              and f & 7 == REAL]
    if params:
        bad.values[params[0]] = math.nan
        bad.dirty[0], bad.dirty[1] = 1, params[0]
    bad.setup_experiment(0.0, None, None)
    bad.enter_initialization_mode()
    bad.exit_initialization_mode()
    bad.messages()


def main(folders):
    namespace = adapter_namespace()
    for folder in folders:
        resources = str(Path(folder, "resources").resolve())
        drive(namespace, resources, Path(folder).name)
    modules = {name: getattr(m, "__file__", None) for name, m in list(sys.modules.items())}
    json.dump({"modules": modules}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1:])
