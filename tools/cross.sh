#!/usr/bin/env bash
# Cross-builds the `pns` binary for the wearable's ARM board on an x86 Debian
# machine:
#
#   tools/cross.sh aarch64    # aarch64-unknown-linux-gnu (tested under qemu)
#   tools/cross.sh armv7      # armv7-unknown-linux-gnueabihf (tested under qemu-arm)
#
# Installs what is missing where it can: the Rust target (`rustup target add`)
# and, when run as root with apt-get, Debian's cross linker and libc
# (gcc-aarch64-linux-gnu libc6-dev-arm64-cross, or gcc-arm-linux-gnueabihf
# libc6-dev-armhf-cross) and qemu-user (for tests/cross.rs). Otherwise it
# says what it needs. Then it runs `cargo build --release --target TRIPLE`
# with CARGO_TARGET_<TRIPLE>_LINKER set, and prints the binary's path
# ($CARGO_TARGET_DIR or target/, then TRIPLE/release/pns).
#
#   --no-install   install nothing, fail with what is missing
#   --check        only report what is installed and what is missing
set -euo pipefail

usage() {
    echo "usage: tools/cross.sh aarch64|armv7 [--no-install] [--check]" >&2
}

arch=""
install=1
check=0
for arg in "$@"; do
    case "$arg" in
        aarch64 | armv7) arch="$arg" ;;
        --no-install) install=0 ;;
        --check) check=1 ;;
        -h | --help) usage; exit 0 ;;
        *) echo "tools/cross.sh: unknown argument '$arg'" >&2; usage; exit 2 ;;
    esac
done
if [ -z "$arch" ]; then
    usage
    exit 2
fi

case "$arch" in
    aarch64)
        triple=aarch64-unknown-linux-gnu
        gcc=aarch64-linux-gnu-gcc
        debs=(gcc-aarch64-linux-gnu libc6-dev-arm64-cross)
        sysroot=/usr/aarch64-linux-gnu
        qemu=qemu-aarch64
        ;;
    armv7)
        triple=armv7-unknown-linux-gnueabihf
        gcc=arm-linux-gnueabihf-gcc
        debs=(gcc-arm-linux-gnueabihf libc6-dev-armhf-cross)
        sysroot=/usr/arm-linux-gnueabihf
        qemu=qemu-arm
        ;;
esac
linker_var="CARGO_TARGET_$(echo "$triple" | tr 'a-z-' 'A-Z_')_LINKER"

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target_dir="${CARGO_TARGET_DIR:-$repo/target}"
binary="$target_dir/$triple/release/pns"

missing=()

# The Rust standard library for the target.
if ! command -v rustup >/dev/null 2>&1; then
    if ! rustc --print sysroot >/dev/null 2>&1 ||
        [ ! -d "$(rustc --print sysroot)/lib/rustlib/$triple" ]; then
        missing+=("the Rust target $triple (no rustup: install its standard library)")
    fi
elif ! rustup target list --installed | grep -qx "$triple"; then
    if [ "$install" = 1 ] && [ "$check" = 0 ]; then
        echo "tools/cross.sh: rustup target add $triple"
        rustup target add "$triple"
    else
        missing+=("the Rust target: rustup target add $triple")
    fi
fi

# Debian's cross linker and the target's libc; qemu-user for the tests.
need_debs=()
command -v "$gcc" >/dev/null 2>&1 || need_debs+=("${debs[0]}")
[ -d "$sysroot/lib" ] || need_debs+=("${debs[1]}")
command -v "$qemu" >/dev/null 2>&1 || need_debs+=(qemu-user)
if [ "${#need_debs[@]}" -gt 0 ]; then
    if [ "$install" = 1 ] && [ "$check" = 0 ] && [ "$(id -u)" = 0 ] &&
        command -v apt-get >/dev/null 2>&1; then
        echo "tools/cross.sh: apt-get install ${need_debs[*]}"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_debs[@]}"
    else
        missing+=("Debian packages: sudo apt-get install ${need_debs[*]}")
    fi
fi

if [ "${#missing[@]}" -gt 0 ]; then
    echo "tools/cross.sh: missing for $arch:" >&2
    for m in "${missing[@]}"; do
        echo "  - $m" >&2
    done
    # qemu-user is needed only by the tests: build without it.
    if [ "$check" = 1 ] || [ "${#missing[@]}" -gt 1 ] ||
        [ "${missing[0]}" != "Debian packages: sudo apt-get install qemu-user" ]; then
        exit 1
    fi
fi
if [ "$check" = 1 ]; then
    echo "tools/cross.sh: everything needed for $arch is installed"
    exit 0
fi

echo "tools/cross.sh: $linker_var=$gcc cargo build --release --target $triple"
start=$(date +%s)
cd "$repo"
env "$linker_var=$gcc" cargo build --release --target "$triple" -p pns
end=$(date +%s)
echo "tools/cross.sh: built in $((end - start)) s"
echo "tools/cross.sh: binary: $binary"
if command -v file >/dev/null 2>&1; then
    file "$binary"
fi
if [ "$arch" = aarch64 ]; then
    echo "tools/cross.sh: the emulated tests use it: PNS_AARCH64_BIN=$binary cargo test --test cross"
fi
echo "tools/cross.sh: run it here: $qemu -L $sysroot $binary --help"
