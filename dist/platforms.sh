#!/usr/bin/env bash
# Builds both FMUs for the platforms FMI tools run on and writes multi-platform archives.
#
#   bash dist/platforms.sh            build (idempotent; a rerun with nothing changed takes seconds)
#   bash dist/platforms.sh test       build, then run dist/test_platforms.py: the binaries run
#                                     under wine and qemu-aarch64, compared with linux64's
#   bash dist/platforms.sh exec CMD…  run CMD inside the build environment (wine, qemu-aarch64,
#                                     the cross binutils); the tests use it
#   TWOLINK_DARWIN=0 bash dist/platforms.sh [test]   the same without darwin (CI: see .ci/run)
#
# What it writes (<target> is CARGO_TARGET_DIR or ./target):
#   <target>/dist/twolink   the tool carrying every platform's binaries: its `package` and
#       `package --mpc-model` write the archives below for any model
#   <target>/dist/twolink_plant.fmu, twolink_mpc.fmu   the archives `twolink package` writes
#       (<target>/fmu/*.fmu: same modelDescription.xml, documentation and resources, byte for
#       byte, and its binaries/linux64) plus binaries/win64, binaries/aarch64-linux,
#       binaries/darwin64 (x86_64 + arm64 universal) and binaries/aarch64-darwin
#   <target>/dist/binaries/<platform>/<modelIdentifier>.<ext>   the same binaries as plain files
#   <target>/dist/driver/<platform>/fmi2_driver[.exe]           the C driver of the tests
#
# linux64 is built by the host's toolchain (`twolink package`). The other platforms are
# cross-built in a Debian sid chroot made with debootstrap, from Debian's packages, Rust's crate
# registry and PyPI only: sid's rustc/cargo with rust-src (win64 and darwin build std with
# -Zbuild-std), sid's Multi-Arch libstd-rust-dev:arm64 for aarch64-linux, mingw-w64 and
# gcc-aarch64-linux-gnu as linkers, cargo-zigbuild with PyPI's ziglang for darwin, and sid's
# wine and qemu-user to run what was built. The chroot, cargo's cache and the build
# directories live in TWOLINK_PLATFORMS_DIR (default <target>/platforms, ~10 GB).
# Every mount is made in a private mount namespace (unshare), so none outlives the script
# and `rm -rf target` is always safe.
#
# Needs root (debootstrap, chroot) and the network to Debian's mirror (the one the host's
# apt uses; TWOLINK_DEBIAN_MIRROR overrides it), Rust's crate registry and PyPI.
set -euo pipefail

SELF="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "${BASH_SOURCE[0]}")"
REPO="$(cd "$(dirname "$SELF")/.." && pwd)"
TARGET="$(mkdir -p "${CARGO_TARGET_DIR:-$REPO/target}" && cd "${CARGO_TARGET_DIR:-$REPO/target}" && pwd)"
ENV_DIR="${TWOLINK_PLATFORMS_DIR:-$TARGET/platforms}"
mkdir -p "$ENV_DIR"
ENV_DIR="$(cd "$ENV_DIR" && pwd)"
SYSROOT="$ENV_DIR/sid"
DIST="$TARGET/dist"
FMUS=(twolink_plant twolink_mpc)
CRATES=(-p twolink-plant-fmu -p twolink-mpc-fmu)
# TWOLINK_DARWIN=0 leaves darwin out (half the build time; nothing here can run it).
DARWIN="${TWOLINK_DARWIN:-1}"

# The chroot's packages. A change here (or in dist/requirements-darwin.txt) reinstalls.
SID_PACKAGES=(
  rustc cargo rust-src libstd-rust-dev:arm64      # toolchain, std sources, aarch64 std
  gcc libc6-dev libclang-dev                      # build scripts; bindgen in fmi-sys
  gcc-mingw-w64-x86-64-win32 mingw-w64-x86-64-dev # win64 linker (no winpthread DLL), headers
  gcc-aarch64-linux-gnu libc6-dev-arm64-cross     # aarch64 linker and compiler, glibc headers
  wine wine64 qemu-user                           # to run the win64 and aarch64 binaries
  python3-venv                                    # cargo-zigbuild and ziglang from PyPI
)
ENV_KEY="sid-v1 ${SID_PACKAGES[*]} $(cat "$REPO/dist/requirements-darwin.txt")"
ZIG_VENV=/opt/twolink-zig

APT_OPTIONS=(-o Acquire::Retries=5 -o Acquire::http::Timeout=60 -o Acquire::https::Timeout=60)

log() { echo "platforms: $*" >&2; }
die() {
  echo "platforms: $*" >&2
  exit 1
}
# The build environment could not be set up (a mirror or registry unreachable after the
# retries): exit status 75 (EX_TEMPFAIL), which tells a failure of the machine's network
# from one of the build or the tests (status 1). .ci/run reports it and goes on.
ENVIRONMENT_UNAVAILABLE=75
die_environment() {
  echo "platforms: build environment unavailable: $*" >&2
  exit "$ENVIRONMENT_UNAVAILABLE"
}

# retry N CMD…: CMD up to N times, 15 s more between each try; a registry that is briefly
# unreachable must not fail the build.
retry() {
  local tries=$1 n=1
  shift
  until "$@"; do
    if [ "$n" -ge "$tries" ]; then
      log "failed $tries times: $*"
      return 1
    fi
    log "try $n of $tries failed, retrying in $((15 * n)) s: $*"
    sleep $((15 * n))
    n=$((n + 1))
  done
}

# The Debian mirror the host's apt uses (sources.list or deb822 .sources), so the chroot
# comes from the same place as the host's own packages.
debian_mirror() {
  if [ -n "${TWOLINK_DEBIAN_MIRROR:-}" ]; then
    echo "$TWOLINK_DEBIAN_MIRROR"
    return
  fi
  local uri
  uri="$({ cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null || true; } |
    awk '$1 == "deb" { for (i = 2; i <= NF; i++) if ($i ~ /^[a-z]+:\/\//) { print $i; break } }' |
    grep -E '/debian/?$' | head -n 1 || true)"
  if [ -z "$uri" ]; then
    uri="$({ cat /etc/apt/sources.list.d/*.sources 2>/dev/null || true; } |
      awk '/^URIs:/ { for (i = 2; i <= NF; i++) print $i }' | grep -E '/debian/?$' | head -n 1 || true)"
  fi
  [ -n "$uri" ] || die "no Debian mirror found in /etc/apt/sources.list*; set TWOLINK_DEBIAN_MIRROR"
  echo "$uri"
}

# The directories the chroot sees at their own paths: the repository, the target dir and
# the environment's dir (each only if not inside one already listed).
shared_dirs() {
  local dirs=("$REPO") d seen
  for d in "$TARGET" "$ENV_DIR"; do
    seen=0
    for s in "${dirs[@]}"; do
      case "$d/" in "$s"/*) seen=1 ;; esac
    done
    [ "$seen" -eq 1 ] || dirs+=("$d")
  done
  printf '%s\n' "${dirs[@]}"
}

# Runs inside `unshare --mount`: mounts what the chroot needs, then becomes CMD in it.
enter() {
  mount -t proc proc "$SYSROOT/proc"
  mount --rbind /dev "$SYSROOT/dev"
  mount --rbind /sys "$SYSROOT/sys"
  local d cwd="$REPO"
  while read -r d; do
    mkdir -p "$SYSROOT$d"
    mount --bind "$d" "$SYSROOT$d"
    # The caller's directory, if the chroot sees it; else the repository.
    case "$PWD/" in "$d"/*) cwd="$PWD" ;; esac
  done < <(shared_dirs)
  # wine wants a private runtime dir.
  mkdir -p "$SYSROOT/run/twolink-xdg"
  chmod 700 "$SYSROOT/run/twolink-xdg"
  local pass=()
  for v in PIP_INDEX_URL PIP_EXTRA_INDEX_URL CARGO_REGISTRIES_CRATES_IO_PROTOCOL; do
    [ -z "${!v:-}" ] || pass+=("$v=${!v}")
  done
  exec chroot "$SYSROOT" /usr/bin/env -i --chdir="$cwd" \
    PATH="$ZIG_VENV/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin" \
    HOME=/root LANG=C.UTF-8 TERM=dumb DEBIAN_FRONTEND=noninteractive \
    CARGO_HOME="$ENV_DIR/cargo-home" CARGO_NET_RETRY=5 CARGO_HTTP_TIMEOUT=60 \
    CARGO_TERM_COLOR=never CARGO_TERM_PROGRESS_WHEN=never \
    PIP_CERT=/etc/ssl/certs/ca-certificates.crt PIP_DEFAULT_TIMEOUT=60 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    XDG_RUNTIME_DIR=/run/twolink-xdg WINEPREFIX="$ENV_DIR/wine" WINEDEBUG=-all WINEDLLOVERRIDES="mscoree,mshtml=" \
    "${pass[@]}" "$@"
}

# in_env CMD…: CMD in the chroot, in a mount namespace of its own.
in_env() {
  unshare --mount --propagation private -- bash "$SELF" __enter "$@"
}

require_root() {
  [ "$(id -u)" -eq 0 ] || die "needs root (debootstrap, chroot and mount namespaces); run it as root or with sudo"
  command -v unshare >/dev/null || die "unshare (util-linux) is missing"
}

host_packages() {
  local need=()
  command -v debootstrap >/dev/null || need+=(debootstrap)
  command -v python3 >/dev/null || need+=(python3)
  if [ ${#need[@]} -gt 0 ]; then
    log "installing ${need[*]} on the host"
    retry 3 apt-get "${APT_OPTIONS[@]}" update -qq || die_environment "apt-get update failed"
    retry 3 env DEBIAN_FRONTEND=noninteractive apt-get "${APT_OPTIONS[@]}" install -y -qq \
      --no-install-recommends "${need[@]}" >/dev/null || die_environment "cannot install ${need[*]}"
  fi
}

bootstrap() {
  if [ -f "$SYSROOT/.twolink-debootstrap-done" ]; then
    return
  fi
  local mirror
  mirror="$(debian_mirror)"
  log "debootstrap sid into $SYSROOT"
  local try
  for try in 1 2 3; do
    rm -rf "$SYSROOT"
    # In a namespace of its own: debootstrap mounts /proc and /sys in the new root.
    if timeout 1800 unshare --mount --propagation private -- \
      debootstrap --variant=minbase --include=ca-certificates sid "$SYSROOT" "$mirror" \
      >"$ENV_DIR/debootstrap.log" 2>&1; then
      touch "$SYSROOT/.twolink-debootstrap-done"
      return
    fi
    log "debootstrap try $try of 3 failed (last lines of $ENV_DIR/debootstrap.log):"
    tail -n 5 "$ENV_DIR/debootstrap.log" >&2
    sleep $((15 * try))
  done
  die_environment "debootstrap failed 3 times"
}

configure_sysroot() {
  if [ -f "$SYSROOT/.twolink-env" ] && [ "$(cat "$SYSROOT/.twolink-env")" = "$ENV_KEY" ]; then
    return
  fi
  log "installing the cross toolchains in the chroot"
  # The mirror may serve a snapshot whose Release file is past its Valid-Until date.
  cat >"$SYSROOT/etc/apt/apt.conf.d/90twolink" <<'EOF'
Acquire::Check-Valid-Until "false";
Acquire::Retries "5";
Acquire::http::Timeout "60";
Acquire::https::Timeout "60";
APT::Install-Recommends "false";
APT::Install-Suggests "false";
EOF
  # No daemon starts inside the chroot.
  printf '#!/bin/sh\nexit 101\n' >"$SYSROOT/usr/sbin/policy-rc.d"
  chmod 755 "$SYSROOT/usr/sbin/policy-rc.d"
  # The host's own CA certificates (a TLS proxy's, if any), for cargo and pip in the chroot.
  local crt
  for crt in /usr/local/share/ca-certificates/*.crt; do
    [ -e "$crt" ] && cp "$crt" "$SYSROOT/usr/local/share/ca-certificates/"
  done
  in_env update-ca-certificates >/dev/null
  in_env dpkg --add-architecture arm64
  retry 3 in_env apt-get "${APT_OPTIONS[@]}" update -qq || die_environment "apt-get update in the chroot failed"
  retry 3 in_env apt-get "${APT_OPTIONS[@]}" install -y -qq "${SID_PACKAGES[@]}" \
    >"$ENV_DIR/apt.log" 2>&1 || {
    tail -n 20 "$ENV_DIR/apt.log" >&2
    die_environment "apt-get install in the chroot failed (log: $ENV_DIR/apt.log)"
  }
  in_env apt-get clean
  [ -x "$SYSROOT$ZIG_VENV/bin/python" ] || in_env python3 -m venv "$ZIG_VENV"
  retry 3 in_env "$ZIG_VENV/bin/pip" install -q --retries 5 --timeout 60 \
    -r "$REPO/dist/requirements-darwin.txt" || die_environment "pip install of dist/requirements-darwin.txt failed"
  echo "$ENV_KEY" >"$SYSROOT/.twolink-env"
}

# The linux64 archives, built by the host's toolchain exactly as `twolink package` writes them.
package_linux64() {
  log "twolink package (linux64, host toolchain)"
  (cd "$REPO" && cargo run --release --quiet -- package)
}

cross_build() {
  local cargo=(cargo build --release --locked "${CRATES[@]}")
  log "win64: cargo build --target x86_64-pc-windows-gnu -Zbuild-std"
  # bindgen (fmi-sys) parses the FMI headers for the target: mingw's stdlib.h includes
  # mm_malloc.h from gcc's own include dir, searched after clang's (whose stddef.h must win).
  in_env bash -c 'exec env RUSTC_BOOTSTRAP=1 \
    CARGO_TARGET_X86_64_PC_WINDOWS_GNU_LINKER=x86_64-w64-mingw32-gcc \
    BINDGEN_EXTRA_CLANG_ARGS_x86_64_pc_windows_gnu="-idirafter $(ls -d /usr/lib/gcc/x86_64-w64-mingw32/*-win32/include | tail -n 1)" \
    "$@"' _ "${cargo[@]}" -Zbuild-std=std,panic_abort --target x86_64-pc-windows-gnu \
    --target-dir "$ENV_DIR/build/win64"
  log "aarch64-linux: cargo build --target aarch64-unknown-linux-gnu"
  in_env env CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc \
    "${cargo[@]}" --target aarch64-unknown-linux-gnu --target-dir "$ENV_DIR/build/aarch64-linux"
  if [ "$DARWIN" = 0 ]; then
    log "darwin: skipped (TWOLINK_DARWIN=0)"
    return
  fi
  log "darwin: cargo zigbuild --target universal2-apple-darwin -Zbuild-std (not run here)"
  # rustc strips Mach-O with rust-objcopy, which only rustup's llvm-tools ship: no strip
  # (release builds have no debug info to strip anyway).
  in_env env RUSTC_BOOTSTRAP=1 CARGO_PROFILE_RELEASE_STRIP=none cargo zigbuild --release --locked "${CRATES[@]}" \
    -Zbuild-std=std,panic_abort --target universal2-apple-darwin \
    --target-dir "$ENV_DIR/build/darwin"
}

# binaries/<platform>/<modelIdentifier>.<ext>, FMI 2.0's folder names (2.0.4: FMI 3.0's
# platform tuples for platforms 2.0 does not name).
collect_binaries() {
  local id
  rm -rf "$DIST/binaries.new"
  mkdir -p "$DIST/binaries.new"/{win64,aarch64-linux}
  for id in "${FMUS[@]}"; do
    cp "$ENV_DIR/build/win64/x86_64-pc-windows-gnu/release/$id.dll" "$DIST/binaries.new/win64/$id.dll"
    cp "$ENV_DIR/build/aarch64-linux/aarch64-unknown-linux-gnu/release/lib$id.so" \
      "$DIST/binaries.new/aarch64-linux/$id.so"
    [ "$DARWIN" = 0 ] && continue
    mkdir -p "$DIST/binaries.new"/{darwin64,aarch64-darwin}
    cp "$ENV_DIR/build/darwin/universal2-apple-darwin/release/lib$id.dylib" \
      "$DIST/binaries.new/darwin64/$id.dylib"
    cp "$ENV_DIR/build/darwin/aarch64-apple-darwin/release/lib$id.dylib" \
      "$DIST/binaries.new/aarch64-darwin/$id.dylib"
  done
}

# <target>/dist/twolink: the tool carrying every platform's binaries (src/bundle's build
# script embeds the folders of TWOLINK_EXTRA_FMU_BINARIES), so its `package` and `package
# --mpc-model` write multi-platform archives. target/release/twolink is rebuilt plain after.
package_every_platform() {
  local id
  log "twolink carrying every platform's binaries: $DIST/twolink"
  (cd "$REPO" && TWOLINK_EXTRA_FMU_BINARIES="$DIST/binaries.new" cargo build --release --quiet --bin twolink)
  cp "$TARGET/release/twolink" "$DIST/twolink.new"
  (cd "$REPO" && cargo build --release --quiet --bin twolink)
  mv "$DIST/twolink.new" "$DIST/twolink"
  "$DIST/twolink" package --out-dir "$DIST" >/dev/null
  # The plain files hold the linux64 binaries too, exactly as the archives store them.
  mkdir -p "$DIST/binaries.new/linux64"
  for id in "${FMUS[@]}"; do
    python3 -c 'import sys, zipfile; sys.stdout.buffer.write(zipfile.ZipFile(sys.argv[1]).read(sys.argv[2]))' \
      "$DIST/$id.fmu" "binaries/linux64/$id.so" >"$DIST/binaries.new/linux64/$id.so"
  done
  rm -rf "$DIST/binaries"
  mv "$DIST/binaries.new" "$DIST/binaries"
}

# The test driver for linux64 (host gcc), win64 (mingw) and aarch64-linux (cross gcc).
build_drivers() {
  local src="$REPO/dist/driver/fmi2_driver.c" out="$DIST/driver"
  local flags=(-O2 -std=c99 -Wall -Wextra -Werror)
  mkdir -p "$out"/{linux64,win64,aarch64-linux}
  gcc "${flags[@]}" -o "$out/linux64/fmi2_driver" "$src" -ldl
  # mingw's own printf (17 significant digits exactly) and no libgcc DLL.
  in_env x86_64-w64-mingw32-gcc "${flags[@]}" -D__USE_MINGW_ANSI_STDIO=1 -static \
    -o "$out/win64/fmi2_driver.exe" "$src"
  in_env aarch64-linux-gnu-gcc "${flags[@]}" -o "$out/aarch64-linux/fmi2_driver" "$src" -ldl
}

build() {
  require_root
  host_packages
  bootstrap
  configure_sysroot
  package_linux64
  cross_build
  collect_binaries
  package_every_platform
  build_drivers
  log "wrote $DIST/twolink_plant.fmu, $DIST/twolink_mpc.fmu and $DIST/binaries/"
}

case "${1:-build}" in
  __enter)
    shift
    enter "$@"
    ;;
  build)
    build
    ;;
  test)
    shift
    build
    bash "$REPO/tests/setup.sh"
    "$REPO/.venv/bin/python" -m pytest -q "$REPO/dist/test_platforms.py" "$@"
    ;;
  exec)
    shift
    [ $# -gt 0 ] || die "exec needs a command"
    require_root
    [ -f "$SYSROOT/.twolink-env" ] || die "no build environment in $SYSROOT yet; run bash dist/platforms.sh first"
    in_env "$@"
    ;;
  *)
    die "unknown command '$1' (allowed: build, test, exec CMD...)"
    ;;
esac
