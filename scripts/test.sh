#!/usr/bin/env bash
# The test command: installs what the tests need beyond the Rust toolchain (the Python
# packages that check our output against other implementations), then runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f tests/python/requirements.txt ]; then
  python3 -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
fi
# The browser tests (tests/browser) drive Debian's Chromium through chromedriver: installed
# here where missing, as root. Where they cannot be installed the browser tests print
# "SKIPPED: no chromium" (on CI, where CI is set, they fail instead).
if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get update && apt-get install -y --no-install-recommends chromium chromium-driver \
      || echo "!!! could not install chromium and chromium-driver: the browser tests will skip" >&2
  else
    echo "!!! chromium or chromedriver missing and not installable here (needs root and apt-get):" \
      "the browser tests will skip" >&2
  fi
fi
# Property tests draw from a fixed seed here so that a CI run can be repeated exactly;
# `cargo test` on its own draws a fresh seed each run and explores further.
export PROPTEST_RNG_SEED="${PROPTEST_RNG_SEED:-20261213}"
cargo test --all-targets
# `--all-targets` leaves out the documentation's examples (the crate-level one calibrates and
# moves a finger on the simulator): they run here.
cargo test --doc
