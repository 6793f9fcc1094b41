#!/usr/bin/env bash
# Installs what a fresh machine lacks (idempotent): libclang for fmi-sys's bindgen, the
# DejaVu font for the plots, libtbb12 for the Ecos co-simulation master used by the
# tests and valgrind for the FMUs' memory check (Debian packages), a Python venv
# with the pinned test harness in .venv/, and one with the wheel's build tools in the
# user's cache directory (wheel_venv_dir). Run from anywhere; needs root (or sudo) only
# if packages are missing.
# Sourcing the file defines the probe functions without running anything (tests do).
set -euo pipefail

# Folders where bindgen's loader (clang-sys) looks for libclang, besides LIBCLANG_PATH.
libclang_dirs() {
  if [ -n "${LIBCLANG_PATH:-}" ]; then echo "$LIBCLANG_PATH"; fi
  if command -v llvm-config >/dev/null 2>&1; then llvm-config --libdir 2>/dev/null || true; fi
  local d
  for d in /usr/lib/llvm-*/lib /usr/lib/x86_64-linux-gnu /usr/lib64 /usr/lib /usr/local/lib; do
    [ -d "$d" ] && echo "$d"
  done
  return 0
}

# True if one of the folders given holds a library bindgen can load: libclang.so,
# libclang.so.N or libclang-N.so*. Debian's libclang-cpp (the C++ interface) does not
# count: bindgen needs the C API, and a machine may have only the C++ one.
has_loadable_libclang() {
  local d f base
  for d in "$@"; do
    for f in "$d"/libclang.so "$d"/libclang.so.* "$d"/libclang-*.so*; do
      [ -e "$f" ] || continue
      base="$(basename "$f")"
      case "$base" in libclang-cpp*) continue ;; esac
      return 0
    done
  done
  return 1
}

libclang_found() {
  local dirs=()
  mapfile -t dirs < <(libclang_dirs)
  has_loadable_libclang "${dirs[@]}"
}

# The venv with the wheel's build tools for the checkout at $1: in the user's cache
# directory, named after its pinned requirements and the Python that runs them, so that
# every checkout on the machine shares one (a fresh clone adds none; ~0.5 GB each).
wheel_venv_dir() {
  local key
  key="$({ cat "$1/tests/wheel-requirements.txt"; python3 --version; } | sha256sum | cut -c1-12)"
  echo "${XDG_CACHE_HOME:-${HOME:-/tmp}/.cache}/twolink/wheel-venv-$key"
}

setup_main() {
  local repo
  repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

  local need=()
  libclang_found || need+=(libclang-dev)
  [ -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] || need+=(fonts-dejavu-core)
  # grep without -q reads all of ldconfig's output: an early exit would SIGPIPE it, and
  # pipefail would turn a match into a failure.
  ldconfig -p 2>/dev/null | grep 'libtbb\.so\.12' >/dev/null || need+=(libtbb12)
  # valgrind: the FMUs' dlopen/dlclose leak and invalid-access check (tests/test_valgrind_fmus.py).
  command -v valgrind >/dev/null 2>&1 || need+=(valgrind)
  if [ ${#need[@]} -gt 0 ]; then
    local sudo_cmd=""
    [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
    echo "setup: installing ${need[*]}"
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${need[@]}" >/dev/null
  fi
  if ! libclang_found; then
    echo "setup: libclang (the C library bindgen loads: libclang.so or libclang-N.so) is" \
      "still missing after installing libclang-dev; install it, or set LIBCLANG_PATH to" \
      "the folder that holds it" >&2
    exit 1
  fi

  local venv="$repo/.venv"
  local stamp="$venv/.requirements"
  if [ ! -x "$venv/bin/python" ] || ! cmp -s "$repo/tests/requirements.txt" "$stamp"; then
    echo "setup: creating the Python venv in .venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q --upgrade pip
    "$venv/bin/pip" install -q -r "$repo/tests/requirements.txt"
    cp "$repo/tests/requirements.txt" "$stamp"
  fi

  # The wheel's build tools in a venv of their own, as a user building the wheel would
  # have them (maturin runs zig as `python3 -m ziglang` from PATH). Outside the source
  # tree: with maturin and ziglang in a venv inside it, the zig build of fmi-sys fails
  # in bindgen ("'stddef.h' file not found"; seen with .venv/ and target/wheel-venv/).
  local wheel_venv
  wheel_venv="$(wheel_venv_dir "$repo")"
  local wheel_stamp="$wheel_venv/.requirements"
  mkdir -p "$(dirname "$wheel_venv")"
  # One checkout at a time builds it (another may share the venv); the stamp, written
  # last, marks a complete one: a run interrupted while installing leaves none, and the
  # next run starts the venv again.
  (
    flock 9
    if [ ! -x "$wheel_venv/bin/maturin" ] || ! cmp -s "$repo/tests/wheel-requirements.txt" "$wheel_stamp"; then
      echo "setup: creating the wheel-building venv in $wheel_venv"
      rm -rf "$wheel_venv"
      python3 -m venv "$wheel_venv"
      "$wheel_venv/bin/pip" install -q -r "$repo/tests/wheel-requirements.txt"
      cp "$repo/tests/wheel-requirements.txt" "$wheel_stamp"
    fi
  ) 9>"$wheel_venv.lock"
  # Left by earlier versions of this script: one such venv per checkout path under the
  # temporary directory, never removed.
  find /tmp "${TMPDIR:-/tmp}" -maxdepth 1 -name 'twolink-wheel-venv-*' -mmin +60 \
    -exec rm -rf {} + 2>/dev/null || true
}

if [ "${BASH_SOURCE[0]}" = "$0" ]; then
  setup_main "$@"
fi
