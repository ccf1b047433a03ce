"""Run FMUs in fmpy on another Python version (test_other_python.py starts it with that
interpreter, which has fmpy and nothing of this project): reads a JSON job on stdin, prints a
JSON result.

Job: {"fmus": [{"path", "ins": [[vr, amplitude]], "outs": [vr]}], "steps", "h", "save_at"}.
For each FMU: the excitation of host_reference.sine_inputs, with the inputs at half their
amplitude during initialization (as fmpy_replay does); at step `save_at` the state is saved
and serialized; after the last step the saved state is set back into the same instance and,
deserialized, into a second instance that was only instantiated, and both replay the rest.
Result per FMU: {"rows": [[t + h, y...]], "again": rows replayed in the same instance,
"fresh": rows replayed in the second one, "log": [lines logged]}.

Job {"faults": {"path", "ins", "outs", "bad": [vr, value]}}: the instance's child process is
stopped (SIGSTOP) before a doStep, then another's killed (SIGKILL), then a parameter is bad;
result: {"hung"|"killed"|"bad": {"error", "seconds", "log"}}.
Job {"linger": path}: instantiates, prints the child's pid, and waits to be killed.
"""
import json
import math
import os
import signal
import sys
import time

from fmpy import extract
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

LOG = []


@fmi2CallbackLoggerTYPE
def logger(env, name, status, category, message):
    LOG.append(f"{status} {message.decode()}")


def callbacks():
    cb = fmi2CallbackFunctions()
    cb.logger = logger
    cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
    return cb


CALLBACKS = None


def instance(path, name, folder):
    global CALLBACKS
    from fmpy import read_model_description
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    CALLBACKS = CALLBACKS or callbacks()
    fmu.instantiate(callbacks=CALLBACKS)
    return fmu


def inputs(ins, steps, h):
    return [(k * h, [a * math.sin((i + 1) * 7.0 * (k * h)) for i, (_, a) in enumerate(ins)])
            for k in range(steps)]


def replay(fmu, vrs, outs, seq, h):
    rows = []
    for t, u in seq:
        fmu.setReal(vrs, u)
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        rows.append([t + h] + fmu.getReal(outs))
    return rows


def run(spec, steps, h, save_at):
    folder = extract(spec["path"])
    ins, outs = spec["ins"], spec["outs"]
    vrs = [vr for vr, _ in ins]
    seq = inputs(ins, steps, h)
    fmu = instance(spec["path"], "first", folder)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal(vrs, [0.5 * a for _, a in ins])
    fmu.exitInitializationMode()
    rows = replay(fmu, vrs, outs, seq[:save_at], h)
    state = fmu.getFMUstate()
    data = fmu.serializeFMUstate(state)
    rows += replay(fmu, vrs, outs, seq[save_at:], h)
    fmu.setFMUstate(state)
    again = replay(fmu, vrs, outs, seq[save_at:], h)
    fmu.freeFMUstate(state)
    second = instance(spec["path"], "second", folder)
    restored = second.deSerializeFMUstate(data)
    second.setFMUstate(restored)
    second.freeFMUstate(restored)
    fresh = replay(second, vrs, outs, seq[save_at:], h)
    for f in (fmu, second):
        f.terminate()
        f.fmi2FreeInstance(f.component)
    return {"rows": rows, "again": again, "fresh": fresh}


def children():
    """Pids of this process's child processes."""
    found = set()
    for task in os.listdir("/proc/self/task"):
        with open(f"/proc/self/task/{task}/children") as f:
            found |= {int(p) for p in f.read().split()}
    return found


def started(spec, name, folder):
    """(initialized instance, pid of the child process it started)."""
    before = children()
    fmu = instance(spec["path"], name, folder)
    (pid,) = children() - before
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, pid


def failure(call):
    """{"error", "seconds", "log"} of a call that must fail."""
    LOG.clear()
    t0 = time.monotonic()
    try:
        call()
        error = None
    except Exception as exc:
        error = str(exc)
    return {"error": error, "seconds": time.monotonic() - t0, "log": list(LOG)}


def faults(spec):
    folder = extract(spec["path"])
    vrs = [vr for vr, _ in spec["ins"]]
    out = {}
    for how, sig in (("hung", signal.SIGSTOP), ("killed", signal.SIGKILL)):
        fmu, pid = started(spec, how, folder)
        replay(fmu, vrs, spec["outs"], inputs(spec["ins"], 3, 1e-3), 1e-3)
        os.kill(pid, sig)
        out[how] = failure(lambda: fmu.doStep(currentCommunicationPoint=0.003,
                                              communicationStepSize=1e-3))
        out[how]["free"] = failure(lambda: fmu.fmi2FreeInstance(fmu.component))
    fmu = instance(spec["path"], "bad", folder)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    vr, value = spec["bad"]
    fmu.setReal([vr], [value])
    out["bad"] = failure(fmu.exitInitializationMode)
    fmu.fmi2FreeInstance(fmu.component)
    return out


def main():
    job = json.load(sys.stdin)
    if "faults" in job:
        json.dump(faults(job["faults"]), sys.stdout)
        return
    if "linger" in job:
        before = children()
        instance(job["linger"], "linger", extract(job["linger"]))
        print(*(children() - before), flush=True)
        time.sleep(120)
        return
    out = {"python": sys.version.split()[0], "fmus": []}
    for spec in job["fmus"]:
        LOG.clear()
        result = run(spec, job["steps"], job["h"], job["save_at"])
        result["log"] = list(LOG)
        out["fmus"].append(result)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
