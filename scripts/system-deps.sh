#!/usr/bin/env bash
# System packages the Python wheels cannot bring: open3d's wheel links against libusb-1.0 and
# libgomp, which slim Debian images lack; `system-deps.sh test` adds Chromium, with which the
# QA report test renders report.html. Installs with apt when it can, otherwise says exactly what
# to install. Does nothing when everything is there.
set -euo pipefail
missing=()
# The cache is read once, not piped into `grep -q`: grep exits at its first match, ldconfig then
# dies of SIGPIPE, and pipefail would count a library that is there as missing.
libs=$(ldconfig -p 2>/dev/null || true)
for lib in libusb-1.0.so.0:libusb-1.0-0 libgomp.so.1:libgomp1; do
  so=${lib%%:*}; pkg=${lib##*:}
  if ! grep -qF "$so" <<<"$libs"; then missing+=("$pkg"); fi
done
if [ "${1:-}" = test ] && ! command -v chromium >/dev/null; then missing+=(chromium); fi
[ ${#missing[@]} -eq 0 ] && exit 0
if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
  echo "installing system packages: ${missing[*]}"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
elif command -v apt-get >/dev/null && command -v sudo >/dev/null; then
  echo "installing system packages (sudo): ${missing[*]}"
  sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
else
  echo "envdream needs these system packages: ${missing[*]}" >&2
  echo "install them with your package manager (Debian/Ubuntu: apt-get install ${missing[*]})" >&2
  exit 1
fi
