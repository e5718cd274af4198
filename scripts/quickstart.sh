#!/usr/bin/env bash
# Sets up, builds and runs trailbvh on a fresh Debian 12 machine (as root, or with sudo).
#   scripts/quickstart.sh demo   installs what is missing, builds, runs the photon density demo
#   scripts/quickstart.sh test   installs what is missing, builds for this CPU (-march=native: its
#                                SIMD lanes) and runs the whole test suite, then again portable
#                                under AddressSanitizer and UndefinedBehaviorSanitizer, then the
#                                multithreaded tests under ThreadSanitizer, the Python package
#                                (pip install . into the virtual environment build-venv/, then
#                                its pytest suite against scipy and numpy), every fuzz target
#                                for 30 s, and the benchmark's --quick smoke run
#   scripts/quickstart.sh fuzz [seconds]  builds the libFuzzer targets of every file reader (clang,
#                                AddressSanitizer, UndefinedBehaviorSanitizer) in build-fuzz/ and
#                                runs each for the given time (default 600 s); a finding fails
#   scripts/quickstart.sh python builds and installs the Python package into build-venv/ and runs
#                                its tests (a part of test)
#   scripts/quickstart.sh bench  the full benchmark as docs/RESULTS.md was made: a build for this
#                                CPU (-march=native, as the peers' figures in PEERS.md), report
#                                into build-bench/report (about an hour on 2 cores, 13 minutes of it
#                                Mantis's preprocessing)
#   scripts/quickstart.sh pybench the Python benchmarks (python/benchmarks) against scipy, pykdtree,
#                                scikit-learn, Open3D, trimesh with embreex and point-cloud-utils,
#                                installed from PyPI into build-venv-bench/; tables, CSVs and plots
#                                into build-venv-bench/report (about 15 minutes on 2 cores)
# Running either twice does no needless work: packages are installed only when missing, build
# folders are configured once and rebuilt incrementally.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-}
jobs=${JOBS:-2}

packages=(build-essential cmake ninja-build pkg-config libeigen3-dev libopenmesh-dev libcli11-dev
          libfmt-dev libpng-dev libgtest-dev libboost-dev libpcl-dev libflann-dev liblz4-dev
          libcgal-dev libembree-dev libnanoflann-dev gnuplot-nox clang-format doxygen
          clang-14 libfuzzer-14-dev libclang-rt-14-dev python3 python3-dev python3-venv)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "== installing: ${missing[*]}"
  sudo=""; [ "$(id -u)" -eq 0 ] || sudo=sudo
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# build DIR [cmake options...]: configure (again, so that a folder made with other options gets
# these; a few seconds, and nothing is rebuilt when they are the same), then build incrementally.
build() {
  local dir=$1; shift
  cmake -S . -B "$dir" -G Ninja "$@"
  cmake --build "$dir" -j "$jobs"
}

# The benchmark's data: $DATA, else the shared scenes when they are there, else none (trailbench
# then uses its procedural stand-ins).
data_dir() {
  local d=${DATA:-../shared/datasets}
  [ -d "$d" ] || d=datasets/none
  echo "$d"
}

# The sanitizer builds (ASan/UBSan, TSan, the fuzz targets) at -O1 with line tables, as the
# sanitizers' own documentation recommends: at RelWithDebInfo's -O2 -g, GCC took over 17 minutes
# and 7-8 GB for each of src/mesh.cpp and src/points.cpp (every traversal x visitor x arity, when
# the batches were still in them), at -O1 -g1 about 5 minutes and 3 GB, which keeps the test
# command under an hour.
sanitize_flags=(-DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG")

# stage NAME: prints how long the previous stage took (the test command's log says where its
# time goes).
stage_start=$SECONDS
stage() {
  echo "== $1 (previous stage: $((SECONDS - stage_start)) s, $SECONDS s in all)"
  stage_start=$SECONDS
}

# The tests ThreadSanitizer runs: everything that queries on several threads.
tsan_tests='Concurrency|Batch|Thread|Api\.|Interleave'

# The Python package, as a user installs it: `pip install .` from this clone (scikit-build-core
# and nanobind from PyPI build the extension against the Debian packages above, incrementally in
# build-python/), into a virtual environment of its own (Debian's Python refuses system-wide
# installs); then its tests, against scipy's cKDTree and numpy brute force.
python_tests() {
  [ -x build-venv/bin/python ] || python3 -m venv build-venv
  local py=build-venv/bin/python
  "$py" -m pip install -q --disable-pip-version-check numpy scipy pytest pytest-timeout dask distributed zarr \
    "scikit-build-core>=0.10" "nanobind>=2.0"
  "$py" -m pip install -q --disable-pip-version-check --no-build-isolation .
  # A test that hangs (a stalled Dask worker, say) fails after 15 minutes with every thread's
  # stack printed, instead of holding CI until its own limit.
  # (run from a folder of their own, away from the source tree)
  mkdir -p build-venv/run
  (cd build-venv/run && ../bin/python -m pytest -q --timeout=900 --timeout-method=thread ../../python/tests)
}

# The fuzz targets (tests/fuzz): built with clang and the sanitizers, the readers only.
fuzz_build() {
  build build-fuzz "${sanitize_flags[@]}" -DCMAKE_CXX_COMPILER=clang++-14 -DTRAILBVH_FUZZ=ON \
        -DTRAILBVH_SANITIZE=address,undefined -DTRAILBVH_WERROR=OFF -DTRAILBVH_BUILD_TESTS=OFF
}
# fuzz_run SECONDS: each target from a fresh seed corpus plus what earlier runs kept in
# build-fuzz/corpus; a crash, hang (10 s), leak or allocation over 1 GB is a finding and fails.
fuzz_run() {
  local secs=$1 failed=0 exe t
  python3 tests/fuzz/make_corpus.py build-fuzz/seed
  for exe in build-fuzz/tests/fuzz/fuzz_*; do
    t=${exe##*/fuzz_}
    mkdir -p "build-fuzz/corpus/$t" "build-fuzz/findings/$t"
    if "$exe" -max_total_time="$secs" -rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10 -print_final_stats=1 \
         -artifact_prefix="build-fuzz/findings/$t/" "build-fuzz/corpus/$t" "build-fuzz/seed/$t" > "build-fuzz/$t.log" 2>&1; then
      echo "== fuzz $t: $(grep -o 'stat::number_of_executed_units: [0-9]*' "build-fuzz/$t.log" | grep -o '[0-9]*$') runs in $secs s, nothing found"
    else
      echo "== fuzz $t: FINDING (build-fuzz/$t.log, input in build-fuzz/findings/$t/)"
      tail -40 "build-fuzz/$t.log"
      failed=1
    fi
  done
  return $failed
}

case "$mode" in
  demo)
    build build -DCMAKE_BUILD_TYPE=Release
    ./build/apps/photon_demo --out photon.png
    ;;
  test)
    # The whole suite built for this CPU (-march=native, as the benchmark and docs/RESULTS.md are):
    # the SIMD lanes it selects (AVX where the CPU has it) are what Wide.SimdLanesEqualTheScalarTest
    # compares with the scalar test. The portable build's lanes (SSE) are tested by the sanitizer
    # build below, which is built without -march=native, and the portable -O3 build by the Python
    # package's tests (pip builds it as a user's install does). One optimised build instead of a
    # portable and a native one keeps the test command well under an hour on 2 cores.
    stage "release build for this CPU and tests"
    build build-native -DCMAKE_BUILD_TYPE=Release -DTRAILBVH_NATIVE=ON -DTRAILBVH_BUILD_TESTS=ON \
          -DTRAILBVH_BUILD_APPS=ON -DTRAILBVH_BUILD_BENCH=ON -DTRAILBVH_WITH_OPENMESH=ON
    (cd build-native && ctest -j "$jobs" --output-on-failure)
    # (trailbench is left out here: it has no tests, and its peers compile for minutes under ASan)
    stage "AddressSanitizer and UndefinedBehaviorSanitizer build and tests"
    build build-sanitize "${sanitize_flags[@]}" -DTRAILBVH_SANITIZE=address,undefined -DTRAILBVH_BUILD_BENCH=OFF
    (cd build-sanitize && ctest -j "$jobs" --output-on-failure)
    # ThreadSanitizer over the core library's multithreaded tests: many threads on one shared
    # index, and every batch on several workers (no file input: PCL's OpenNI dependency trips
    # TSan in its static initialisation).
    stage "ThreadSanitizer build and tests"
    build build-tsan "${sanitize_flags[@]}" -DTRAILBVH_SANITIZE=thread -DTRAILBVH_BUILD_APPS=OFF \
          -DTRAILBVH_WITH_OPENMESH=OFF
    (cd build-tsan && ctest -j "$jobs" --output-on-failure -R "$tsan_tests")
    stage "Python package and tests"
    python_tests
    stage "fuzz targets"
    fuzz_build
    fuzz_run 30
    stage "trailbench --quick"
    # The benchmark as a smoke test: small, on the shared scenes when they are there; it fails
    # when a peer's answers differ from trailbvh's.
    ./build-native/apps/trailbench --quick --data "$(data_dir)" --out build-native/bench-quick
    stage "done"
    ;;
  fuzz)
    fuzz_build
    fuzz_run "${2:-600}"
    ;;
  python)
    python_tests
    ;;
  pybench)
    [ -x build-venv-bench/bin/python ] || python3 -m venv build-venv-bench
    build-venv-bench/bin/python -m pip install -q --disable-pip-version-check numpy scipy pykdtree \
      scikit-learn open3d trimesh embreex rtree point-cloud-utils matplotlib "scikit-build-core>=0.10" "nanobind>=2.0"
    build-venv-bench/bin/python -m pip install -q --disable-pip-version-check --no-build-isolation .
    mkdir -p build-venv-bench/report
    build-venv-bench/bin/python python/benchmarks/bench_points.py --out build-venv-bench/report |
      tee build-venv-bench/report/points.md
    build-venv-bench/bin/python python/benchmarks/bench_mesh.py --data "$(data_dir)" --out build-venv-bench/report |
      tee build-venv-bench/report/mesh.md
    ;;
  bench)
    build build-bench -DCMAKE_BUILD_TYPE=Release -DTRAILBVH_NATIVE=ON -DTRAILBVH_BUILD_TESTS=OFF
    ./build-bench/apps/trailbench --data "$(data_dir)" --out build-bench/report
    ;;
  *)
    echo "usage: $0 demo|test|python|fuzz [seconds]|bench|pybench" >&2
    exit 2
    ;;
esac
