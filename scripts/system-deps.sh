#!/usr/bin/env bash
# Install the Debian packages pastel needs, only when they are missing.
#   libusb-1.0-0   open3d's libraries link libusb-1.0.so.0: `import open3d` fails without it
# Extra packages on the command line, e.g. `chromium` for the report's browser test (.ci/run).
# Usage: scripts/system-deps.sh [extra-package ...]
set -euo pipefail

need=()
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || need+=(libusb-1.0-0)
for pkg in "$@"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed' || need+=("$pkg")
done
[ ${#need[@]} -eq 0 ] && exit 0

if [ "$(id -u)" -eq 0 ]; then
  sudo_cmd=()
elif command -v sudo >/dev/null 2>&1; then
  sudo_cmd=(sudo)
else
  echo "pastel needs the Debian packages: ${need[*]}" >&2
  echo "run as root: apt-get update && apt-get install -y --no-install-recommends ${need[*]}" >&2
  exit 1
fi
echo "installing Debian packages: ${need[*]}"
"${sudo_cmd[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${need[@]}"
