#!/usr/bin/env bash
# The compiled kernels under AddressSanitizer and UndefinedBehaviorSanitizer.
#
# Builds rangeloc.hazmat._core in debug with -fsanitize=address,undefined (the
# CMake option RANGELOC_SANITIZE; every finding aborts: -fno-sanitize-recover),
# installs it into a venv of its own (so the developer's editable install is
# untouched), and runs the kernel tests and the end-to-end tests of degenerate
# maps and three-or-more readings under it.  Python itself is not
# instrumented: the ASan runtime is preloaded into it (LD_PRELOAD) and leak
# detection is off (the interpreter keeps its objects to the end).
#
# Usage (from anywhere; about 3 minutes on 2 cores, the first build included):
#
#     bash tools/sanitize.sh                         # the default test selection
#     bash tools/sanitize.sh tests/test_kernels.py -x  # any pytest arguments
#
# Tests that draw with matplotlib cannot run this way: its ft2font extension
# (a manylinux wheel) aborts in ASan's C++-exception interceptor when it is
# imported, whatever rangeloc does.  The rest of the suite can:
#
#     bash tools/sanitize.sh tests -n 2 -k "not is_fast" --ignore=tests/test_viewer_browser.py
#
# Environment: RANGELOC_SANITIZERS (default address,undefined,float-cast-overflow:
# float-to-integer conversions out of range are undefined behaviour too, but
# not part of GCC's -fsanitize=undefined), RANGELOC_SANITIZE_VENV (default
# build/sanitize-venv; a plain venv, not --system-site-packages: a rangeloc
# installed in the base interpreter, editable above all, would shadow the
# sanitized build).
# Exit status: pytest's (non-zero on any sanitizer report).
set -euo pipefail
cd "$(dirname "$0")/.."

SANITIZERS="${RANGELOC_SANITIZERS:-address,undefined,float-cast-overflow}"
VENV="${RANGELOC_SANITIZE_VENV:-build/sanitize-venv}"
PY="$VENV/bin/python"

if [ ! -x "$PY" ]; then
    python3 -m venv "$VENV"
fi
"$PY" -m pip install -q "scikit-build-core>=0.10" "nanobind>=2.0"
# Debug, sanitized, in a build directory of its own (not the editable
# install's); the test extras come along (usually present already).
"$PY" -m pip install -q --no-build-isolation \
    -Ccmake.build-type=Debug \
    -Ccmake.define.RANGELOC_SANITIZE="$SANITIZERS" \
    -Cbuild-dir=build/sanitize \
    ".[test]"

# The tests must import the sanitized build, not another rangeloc on the path.
# (Found, not imported: the sanitized extension loads only under the preload below.)
"$PY" -c "import importlib.util, pathlib, sys; p = pathlib.Path(importlib.util.find_spec('rangeloc').origin).resolve(); \
sys.exit(0 if pathlib.Path(sys.prefix).resolve() in p.parents else 'sanitize: rangeloc imports from ' + str(p) + ', not ' + sys.prefix)"

CXX="${CXX:-g++}"
ASAN_LIB="$("$CXX" -print-file-name=libasan.so)"
[ -f "$ASAN_LIB" ] || { echo "sanitize: no libasan.so next to $CXX" >&2; exit 2; }

if [ "$#" -eq 0 ]; then
    # Timing assertions mean nothing in a debug build under sanitizers.
    set -- tests/test_kernels.py tests/test_degenerate.py tests/test_three_readings.py \
        -k "not is_fast" -q -p no:cacheprovider
fi

# libstdc++ right after the ASan runtime: Python itself is C, so otherwise the
# runtime finds no real __cxa_throw to forward to and aborts at the first C++
# exception (a kernel's ValueError on bad input) with "CHECK failed ... __cxa_throw".
STDCXX_LIB="$("$CXX" -print-file-name=libstdc++.so)"
export LD_PRELOAD="$ASAN_LIB $STDCXX_LIB${LD_PRELOAD:+ $LD_PRELOAD}"
export ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:strict_string_checks=1:check_initialization_order=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
# The sanitized build is the one tested (rangeloc from the venv, not src/).
"$PY" -c "import rangeloc.hazmat._core as m, sys; print('sanitize: testing', m.__file__, file=sys.stderr)"
exec "$PY" -m pytest "$@"
