#!/usr/bin/env bash
# Debian's Chromium and its WebDriver, for the end-to-end viewer tests
# (tests/test_viewer_browser.py drives /usr/bin/chromium through
# /usr/bin/chromedriver).  Idempotent and quiet: does nothing when both are
# installed, prints apt's log only when the install fails.
set -euo pipefail

if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]; then
    exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
log="$(mktemp)"
trap 'rm -f "$log"' EXIT

install() {
    $SUDO apt-get update -qq >>"$log" 2>&1 &&
        $SUDO apt-get install -y -qq chromium chromium-driver >>"$log" 2>&1
}

# One retry: a mirror can be briefly out of step with its index.
if ! install && ! { sleep 5; install; }; then
    echo "browser-setup: apt-get install chromium chromium-driver failed:" >&2
    tail -n 40 "$log" >&2
    exit 1
fi

if ! [ -x /usr/bin/chromium ] || ! [ -x /usr/bin/chromedriver ]; then
    echo "browser-setup: chromium or chromedriver missing after install" >&2
    exit 1
fi
echo "browser-setup: $(/usr/bin/chromium --version 2>/dev/null | head -n 1)"
