#!/usr/bin/env bash
# Installs Debian's chromium and chromium-driver for the browser test of ibps-web, when missing.
# Idempotent: does nothing when both are on PATH. Needs root (CI runs as root).
set -euo pipefail
if command -v chromium >/dev/null && command -v chromedriver >/dev/null; then
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq chromium chromium-driver >/dev/null
command -v chromium && command -v chromedriver
