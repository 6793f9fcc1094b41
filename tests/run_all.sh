#!/usr/bin/env bash
# Runs every test of the project: Rust unit/integration tests of all crates, the wheel,
# and the pytest + fmpy co-simulation suite. Fails if pytest collects no test.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
bash tests/setup.sh

# Everything the tests put in the temporary directory (extracted FMUs, pytest's and
# tempfile's directories, dask's scratch space) goes to one directory of this run,
# removed when it ends, pass or fail: repeated runs on one machine leave nothing behind.
# Outside the checkout, so that the installed tool's tests run outside it.
TMPDIR="$(mktemp -d "${TMPDIR:-/tmp}/twolink-tests.XXXXXX")"
export TMPDIR
trap 'rm -rf "$TMPDIR"' EXIT

echo "== package the FMUs (release build)"
cargo run --release --quiet -- package

echo "== cargo test (release)"
cargo test --release --workspace --quiet

# The wheel a user installs (README "Install"), for tests/test_install.py.
echo "== wheel (maturin, manylinux2014)"
rm -f target/wheels/twolink-*.whl
# shellcheck source=tests/setup.sh
source "$repo/tests/setup.sh"
PATH="$(wheel_venv_dir "$repo")/bin:$PATH" maturin build --release --quiet --zig \
  --compatibility manylinux2014 --out target/wheels
export TWOLINK_WHEEL
TWOLINK_WHEEL="$(ls target/wheels/twolink-*.whl)"

echo "== pytest"
export TWOLINK_SKIP_PACKAGE=1
set +e
.venv/bin/python -m pytest -q tests "$@"
status=$?
set -e
if [ "$status" -eq 5 ]; then
  echo "pytest collected no tests" >&2
  exit 1
fi
exit "$status"
