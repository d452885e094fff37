#!/usr/bin/env bash
# Installs the Debian packages the product needs when they are missing: the runtime
# libraries of the pydrake wheel, Mesa EGL for headless VTK rendering, and Chromium for
# the replay browser test. Does nothing when everything is present.
set -euo pipefail
packages=(libegl1 libegl-mesa0 libgl1-mesa-dri libx11-6 libsm6 libglib2.0-0 chromium)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "setup: installing Debian packages: ${missing[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
