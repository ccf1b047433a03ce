#!/usr/bin/env bash
# System tools the tests use beyond Python: gcc (the FMUs' native layer, the C test host),
# valgrind, Java 17 and Maven (the FMI4j host), bubblewrap (the sandbox without Python in
# which the portable FMUs run), libclang (fmi-sim's build: `make fmi-sim`, cargo, binds the FMI
# headers with bindgen; not needed once it is built). As root with apt-get, the
# missing ones are installed (Debian packages); otherwise they are named, and the tests that
# need them fail.
set -euo pipefail
need=()
command -v gcc >/dev/null 2>&1 || need+=(gcc libc6-dev)
command -v valgrind >/dev/null 2>&1 || need+=(valgrind)
command -v javac >/dev/null 2>&1 || need+=(openjdk-17-jdk-headless)
command -v mvn >/dev/null 2>&1 || need+=(maven)
command -v bwrap >/dev/null 2>&1 || need+=(bubblewrap)
if [ ! -x "${FMI_SIM_BIN:-}" ] && \
        ! ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1; then
    need+=(libclang-dev)
fi
if [ ! -x "${FMI_SIM_BIN:-}" ] && ! command -v "${CARGO:-cargo}" >/dev/null 2>&1; then
    echo ".ci/tools.sh: fmi-sim is built with cargo, which is missing (rustup's, 1.85 or newer:" \
         "Debian's is too old for its edition 2024)" >&2
fi
[ ${#need[@]} -eq 0 ] && exit 0
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
else
    echo ".ci/tools.sh: missing ${need[*]}; install them (Debian packages)" >&2
fi
