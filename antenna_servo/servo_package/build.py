"""Package the six block FMUs into the servo's SSP archive (SSP 1.0, or 2.0 with --ssp 2.0).

    python -m antenna_servo.servo_package.build --fmus build/fmus --out build/antenna_servo.ssp
    python -m antenna_servo.servo_package.build --ssp 2.0 --fmus build/fmus \
        --out build/antenna_servo_ssp2.ssp

Layout: SystemStructure.ssd at the root; resources/<component>.fmu, the
parameter sets resources/<set>.ssv (topology.PARAMETER_SETS), and one engine variant of
the SSD per set, resources/engines/<set>/SystemStructure.ssd (see writer.ssd).  Every file is
validated against the schemas of its SSP version before it is written.  The components are
the `<component>.fmu` files of the --fmus folder, FMI 2.0 or 3.0 (SSP 2.0 allows both; each
component's types follow its FMU's).  Entries are sorted and timestamps fixed, so building
twice gives the same bytes.
"""
import argparse
import sys
from pathlib import Path

from ..fmi.archive import write_zip
from ..fmi.errors import HostError
from ..fmi.model_description import read_fmu
from ..ssp import schema
from . import parameters, writer
from .topology import COMPONENTS, PARAMETER_SETS, SSD_NAME, engine_ssd_path, fmu_path, ssv_path

#: the package each SSP version is written to by default
DEFAULT_OUT = {"1.0": "build/antenna_servo.ssp", "2.0": "build/antenna_servo_ssp2.ssp"}


def package_files(fmu_dir, version="1.0"):
    """{archive name: bytes} of the whole package, SSP `version` ('1.0' or '2.0')."""
    fmu_dir = Path(fmu_dir)
    paths = {c: fmu_dir / f"{c}.fmu" for c in COMPONENTS}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"FMUs not found: {', '.join(missing)} (run `make fmus`)")
    infos = {c: read_fmu(p) for c, p in paths.items()}
    if version == "1.0":
        newer = [f"{c} (FMI {i.fmi_version})" for c, i in infos.items() if i.fmi_version != "2.0"]
        if newer:
            raise ValueError(f"{fmu_dir}: SSP 1.0 takes FMI 2.0 FMUs; {', '.join(newer)}: "
                             "build the SSP 2.0 package (--ssp 2.0)")
    defaults = {c: parameters.fmu_defaults(p) for c, p in paths.items()}
    unit_table = {}
    for info in infos.values():
        unit_table.update(info.unit_attributes)
    files = {SSD_NAME: writer.ssd(infos, version=version)}
    for name in PARAMETER_SETS:
        params = parameters.parameter_set(name, infos, defaults)
        files[ssv_path(name)] = writer.ssv(name, PARAMETER_SETS[name][2], params, unit_table,
                                           version)
        files[engine_ssd_path(name)] = writer.ssd(infos, engine_set=(name, params),
                                                  version=version)
    for label, data in files.items():
        schema.validate(data, "ssd" if label.endswith(".ssd") else "ssv", label=label,
                        version=version)
    for c, p in paths.items():
        files[fmu_path(c)] = p.read_bytes()
    return files


def main(argv=None, prog=None):
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", default="build/fmus", help="folder with <component>.fmu")
    parser.add_argument("--out", default=None, help="archive to write (default "
                        "build/antenna_servo.ssp, with --ssp 2.0 build/antenna_servo_ssp2.ssp)")
    parser.add_argument("--ssp", default="1.0", choices=schema.VERSIONS,
                        help="the SSP version to write (default 1.0)")
    args = parser.parse_args(argv)
    if args.out is None:
        args.out = DEFAULT_OUT[args.ssp]
    try:
        files = package_files(args.fmus, args.ssp)
        out = write_zip(args.out, files.items(), first=(SSD_NAME,))
    except (OSError, ValueError, HostError) as exc:
        print(f"servo_package.build: error: {exc}", file=sys.stderr)
        return 1
    print(f"built {out} ({len(files)} files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
