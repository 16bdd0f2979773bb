#!/usr/bin/env bash
# Makes the clean Debian system that tests/deb.rs installs the package into:
# a bookworm chroot (debootstrap, minbase and systemd, about 250 MB), for
# this machine's architecture, at target/deb/root (or DIR).
#
#   tools/deb-chroot.sh [DIR]
#
# Needs root (debootstrap, and the test's chroot) and Debian's mirror;
# installs debootstrap with apt-get when it is missing. The test copies the
# chroot for each case, so this one stays clean; run this again to refresh it.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
root="${1:-${CARGO_TARGET_DIR:-$repo/target}/deb/root}"
suite="${PNS_DEB_SUITE:-bookworm}"
mirror="${PNS_DEB_MIRROR:-http://deb.debian.org/debian}"

if [ "$(id -u)" -ne 0 ]; then
    echo "tools/deb-chroot.sh: needs root (debootstrap and chroot)" >&2
    exit 2
fi
if ! command -v debootstrap >/dev/null; then
    if command -v apt-get >/dev/null; then
        apt-get install -y debootstrap
    else
        echo "tools/deb-chroot.sh: no debootstrap (Debian: apt-get install debootstrap)" >&2
        exit 2
    fi
fi
rm -rf "$root.new"
mkdir -p "$(dirname "$root")"
debootstrap --variant=minbase --include=systemd "$suite" "$root.new" "$mirror"
# What debootstrap leaves for the next apt run is not part of a clean system.
rm -rf "$root.new/var/cache/apt/archives/"*.deb
rm -rf "$root"
mv "$root.new" "$root"
echo "tools/deb-chroot.sh: $suite in $root ($(du -sh "$root" | cut -f1))"
