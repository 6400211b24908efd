#!/usr/bin/env bash
# Build benchmarks/gcopter/gcopter_measure.cpp against GCOPTER's header-only core. Fetches nothing.
# Idempotent: rebuilds only when the driver, a GCOPTER header or the flags changed.
#
#   build.sh [GCOPTER_SRC [BUILD_DIR]]     (or: GCOPTER_SRC=... GCOPTER_BUILD=... build.sh)
#
# GCOPTER_SRC : the peer's tree holding include/gcopter/*.hpp (default: shared/peers/gcopter/src
#               in the first ancestor directory of this repository that has one)
# BUILD_DIR   : where bin/gcopter_measure goes (default ~/.cache/morphquad-peers/gcopter)
# Env         : CXX (default g++), CXXFLAGS (default "-O3 -DNDEBUG"), EIGEN_INC, OMPL_INC
# Needs       : Eigen 3 and OMPL with its Boost headers (Debian: apt-get install -y libeigen3-dev libompl-dev)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

find_peer() {
  local d="$HERE"
  while [[ "$d" != "/" ]]; do
    if [[ -f "$d/shared/peers/gcopter/src/include/gcopter/gcopter.hpp" ]]; then
      echo "$d/shared/peers/gcopter/src"; return 0
    fi
    d="$(dirname "$d")"
  done
  return 1
}

SRC="${1:-${GCOPTER_SRC:-$(find_peer || true)}}"
BUILD="${2:-${GCOPTER_BUILD:-$HOME/.cache/morphquad-peers/gcopter}}"
[[ -n "$SRC" ]] || { echo "GCOPTER's sources not found: pass GCOPTER_SRC (the tree with include/gcopter)" >&2; exit 2; }
SRC="$(cd "$SRC" && pwd)"
[[ -f "$SRC/include/gcopter/gcopter.hpp" ]] || { echo "not a GCOPTER tree (no include/gcopter/gcopter.hpp): $SRC" >&2; exit 2; }

CXX="${CXX:-g++}"
CXXFLAGS="${CXXFLAGS:--O3 -DNDEBUG}"
EIGEN_INC="${EIGEN_INC:-/usr/include/eigen3}"
OMPL_INC="${OMPL_INC:-$(ls -d /usr/include/ompl-* 2>/dev/null | sort -V | tail -1)}"
[[ -f "$EIGEN_INC/Eigen/Eigen" ]] || { echo "Eigen not found in $EIGEN_INC (apt-get install -y libeigen3-dev)" >&2; exit 2; }
[[ -n "$OMPL_INC" && -f "$OMPL_INC/ompl/geometric/planners/rrt/InformedRRTstar.h" ]] \
  || { echo "OMPL headers not found (apt-get install -y libompl-dev, or set OMPL_INC)" >&2; exit 2; }

mkdir -p "$BUILD/bin"; BUILD="$(cd "$BUILD" && pwd)"
FLAGS="-std=c++17 $CXXFLAGS"
INCS="-I$SRC/include -isystem $EIGEN_INC -isystem $OMPL_INC"
DRV="$HERE/gcopter_measure.cpp"
BIN="$BUILD/bin/gcopter_measure"
STAMP="$BUILD/flags.txt"
NEWFLAGS="$CXX $FLAGS $INCS -lompl | $($CXX --version | head -1) | $(cat "$SRC/UPSTREAM_COMMIT" 2>/dev/null || echo unknown)"
if [[ ! -f "$STAMP" || "$(cat "$STAMP")" != "$NEWFLAGS" ]]; then
  rm -f "$BIN"; echo "$NEWFLAGS" > "$STAMP"
fi
if [[ ! -x "$BIN" || "$DRV" -nt "$BIN" || -n "$(find "$SRC/include/gcopter" -newer "$BIN" 2>/dev/null)" ]]; then
  echo "  CXX gcopter_measure.cpp  (one translation unit with the whole core: about a minute on 2 cores)"
  $CXX $FLAGS $INCS "$DRV" -o "$BIN.tmp" -lompl
  mv "$BIN.tmp" "$BIN"
fi
echo "built $BIN  (flags: $FLAGS; GCOPTER from $SRC)"
