#!/usr/bin/env bash
# Builds KISS-ICP's C++ library and our driver kiss_icp_run out of tree, for the same-run
# comparison (tools/bench/peer_compare.sh, BENCHMARK.md). Nothing of KISS-ICP enters this
# repository and CI never runs this. No downloads: its dependencies come from Debian packages,
# and Sophus, which Debian 12 does not package, from a source tree the caller names.
#
#   tools/bench/kiss_icp/build.sh SRC_PATH [BUILD_DIR] [--sophus SOPHUS_SRC]
#
# SRC_PATH: a KISS-ICP source tree (with cpp/kiss_icp) or a bare git snapshot of one (HEAD is
# taken). BUILD_DIR: default /tmp/kiss-icp-build. SOPHUS_SRC (or $SOPHUS_SRC): a Sophus source
# tree or bare git snapshot, needed unless libsophus-dev is installed; from git the tag 1.24.6,
# the version KISS-ICP's 3rdparty/sophus pins, when it is there, else HEAD.
# Prints the driver's path as its last line on stdout; everything else goes to stderr.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"

die() { echo "build.sh: $*" >&2; exit 1; }
usage() { sed -n '7,13p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }

src="" build="/tmp/kiss-icp-build" sophus="${SOPHUS_SRC:-}"
positional=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --sophus) [[ $# -ge 2 ]] || usage; sophus="$2"; shift 2 ;;
    -h|--help) usage ;;
    *) positional+=("$1"); shift ;;
  esac
done
[[ ${#positional[@]} -ge 1 && ${#positional[@]} -le 2 ]] || usage
src="${positional[0]}"
[[ ${#positional[@]} -eq 2 ]] && build="${positional[1]}"
mkdir -p "$build" && build="$(cd "$build" && pwd)"

installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }
need_pkg() { installed "$1" || die "missing Debian package $1 ($2): apt-get install $1"; }
need_pkg cmake "CMake 3.25 or newer"
need_pkg g++ "the C++ compiler"
need_pkg libeigen3-dev "Eigen 3.4"
need_pkg libtbb-dev "oneTBB"
need_pkg robin-map-dev "tsl::robin_map (Debian's name; upstream calls it tsl-robin-map)"
generator=()
command -v ninja >/dev/null && generator=(-G Ninja)

is_bare() { [[ -d "$1" ]] && git -C "$1" rev-parse --is-bare-repository 2>/dev/null | grep -q true; }

# Extracts tree-ish `rev` of bare git dir `repo`, paths `what`, into `dest` (replacing it).
extract() {
  local repo="$1" rev="$2" dest="$3"; shift 3
  command -v git >/dev/null || die "missing Debian package git (to read a bare git snapshot): apt-get install git"
  rm -rf "$dest" && mkdir -p "$dest"
  git -C "$repo" archive "$rev" "$@" | tar -x -C "$dest"
  git -C "$repo" rev-parse "$rev^{commit}" > "$dest/COMMIT"
}

# KISS-ICP's C++ part.
if is_bare "$src"; then
  extract "$src" HEAD "$build/src/kiss-icp" cpp
  kiss_cpp="$build/src/kiss-icp/cpp/kiss_icp"
  echo "build.sh: KISS-ICP $(cat "$build/src/kiss-icp/COMMIT") from $src" >&2
elif [[ -f "$src/cpp/kiss_icp/CMakeLists.txt" ]]; then
  kiss_cpp="$(cd "$src/cpp/kiss_icp" && pwd)"
elif [[ -f "$src/CMakeLists.txt" && -d "$src/pipeline" && -d "$src/core" ]]; then
  kiss_cpp="$(cd "$src" && pwd)"
else
  die "$src is neither a KISS-ICP source tree (cpp/kiss_icp/CMakeLists.txt) nor a bare git snapshot of one"
fi
case "$kiss_cpp" in "$(cd "$here/../../.." && pwd)"/*) die "KISS-ICP's source must live outside this repository" ;; esac

# Sophus: Debian's when installed, else the caller's source, installed (headers) into the build dir.
prefix="$build/prefix"
if ! installed libsophus-dev; then
  [[ -n "$sophus" ]] || die "Sophus not found: Debian 12 does not package it (libsophus-dev exists from Debian 13 on).
  Install libsophus-dev, or pass --sophus DIR (or SOPHUS_SRC=DIR): a Sophus source tree or bare git snapshot, 1.24.6 as KISS-ICP pins"
  if is_bare "$sophus"; then
    rev=HEAD
    git -C "$sophus" rev-parse -q --verify "refs/tags/1.24.6^{commit}" >/dev/null && rev=1.24.6
    extract "$sophus" "$rev" "$build/src/sophus"
    echo "build.sh: Sophus $rev ($(cat "$build/src/sophus/COMMIT")) from $sophus" >&2
    sophus="$build/src/sophus"
  fi
  [[ -f "$sophus/sophus/se3.hpp" ]] || die "$sophus is not a Sophus source tree (no sophus/se3.hpp)"
  cmake --no-warn-unused-cli -S "$sophus" -B "$build/sophus-build" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$prefix" \
    -DBUILD_SOPHUS_TESTS=OFF -DBUILD_SOPHUS_EXAMPLES=OFF -DBUILD_PYTHON_BINDINGS=OFF -DSOPHUS_INSTALL=ON \
    -DSOPHUS_USE_BASIC_LOGGING=ON >&2
  cmake --install "$build/sophus-build" >&2
fi

# KISS-ICP (its own flags: Release, C++17, -Werror) and our driver (the project's warning set).
cmake -S "$here" -B "$build/driver" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" \
  -DKISS_ICP_CPP_DIR="$kiss_cpp" >&2
cmake --build "$build/driver" --target kiss_icp_run -j "$(nproc)" >&2
echo "$build/driver/kiss_icp_run"
