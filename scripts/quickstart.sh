#!/usr/bin/env bash
# Sets up, builds and runs trailbvh on a fresh Debian 12 machine (as root, or with sudo).
#   scripts/quickstart.sh demo   installs what is missing, builds, runs the photon density demo
#   scripts/quickstart.sh test   installs what is missing, builds, runs the whole test suite,
#                                then again under AddressSanitizer and UndefinedBehaviorSanitizer,
#                                then the benchmark's --quick smoke run
#   scripts/quickstart.sh bench  the full benchmark as docs/RESULTS.md was made: a build for this
#                                CPU (-march=native, as the peers' figures in PEERS.md), report
#                                into build-bench/report (about 20 minutes on 2 cores)
# Running either twice does no needless work: packages are installed only when missing, build
# folders are configured once and rebuilt incrementally.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-}
jobs=${JOBS:-2}

packages=(build-essential cmake ninja-build pkg-config libeigen3-dev libopenmesh-dev libcli11-dev
          libfmt-dev libpng-dev libgtest-dev libboost-dev libpcl-dev libflann-dev liblz4-dev
          libcgal-dev libembree-dev libnanoflann-dev gnuplot-nox clang-format doxygen)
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

# build DIR [cmake options...]: configure once, then build incrementally.
build() {
  local dir=$1; shift
  if [ ! -f "$dir/build.ninja" ]; then
    cmake -S . -B "$dir" -G Ninja "$@"
  fi
  cmake --build "$dir" -j "$jobs"
}

# The benchmark's data: $DATA, else the shared scenes when they are there, else none (trailbench
# then uses its procedural stand-ins).
data_dir() {
  local d=${DATA:-../shared/datasets}
  [ -d "$d" ] || d=datasets/none
  echo "$d"
}

case "$mode" in
  demo)
    build build -DCMAKE_BUILD_TYPE=Release
    ./build/apps/photon_demo --out photon.png
    ;;
  test)
    build build -DCMAKE_BUILD_TYPE=Release
    (cd build && ctest -j "$jobs" --output-on-failure)
    build build-sanitize -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTRAILBVH_SANITIZE=address,undefined
    (cd build-sanitize && ctest -j "$jobs" --output-on-failure)
    # The benchmark as a smoke test: small, on the shared scenes when they are there; it fails
    # when a peer's answers differ from trailbvh's.
    ./build/apps/trailbench --quick --data "$(data_dir)" --out build/bench-quick
    ;;
  bench)
    build build-bench -DCMAKE_BUILD_TYPE=Release -DTRAILBVH_NATIVE=ON -DTRAILBVH_BUILD_TESTS=OFF
    ./build-bench/apps/trailbench --data "$(data_dir)" --out build-bench/report
    ;;
  *)
    echo "usage: $0 demo|test|bench" >&2
    exit 2
    ;;
esac
