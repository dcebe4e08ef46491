#!/usr/bin/env bash
# Builds the Zenoh router (zenohd) and its REST and storage-manager plugins
# at the workspace's zenoh version, with this toolchain, into a cache
# directory; prints that directory (bin/zenohd, lib/libzenoh_plugin_*.so).
# Idempotent: a complete build is reused.
#
#   bash deploy/zenohd.sh            # -> ~/.cache/cis/zenohd-<version>-<rustc>
#   CIS_ZENOHD_DIR=/opt/zenohd bash deploy/zenohd.sh
#
# zenohd refuses a plugin built from another zenoh version or toolchain, so
# each plugin is built from its own published source as the root package
# (with its own Cargo.lock), not as a dependency of ours.
set -euo pipefail
cd "$(dirname "$0")/.."

version=$(awk '/^name = "zenoh"$/ { getline; gsub(/"/, "", $3); print $3; exit }' Cargo.lock)
[ -n "$version" ] || { echo "deploy/zenohd.sh: no zenoh package in Cargo.lock" >&2; exit 1; }
rustc_version=$(rustc --version | awk '{ print $2 }')
dir=${CIS_ZENOHD_DIR:-$HOME/.cache/cis/zenohd-$version-rustc-$rustc_version}
plugins=(zenoh-plugin-rest zenoh-plugin-storage-manager)

complete() {
    [ -x "$dir/bin/zenohd" ] || return 1
    for plugin in "${plugins[@]}"; do
        [ -f "$dir/lib/lib${plugin//-/_}.so" ] || return 1
    done
}

if complete; then
    echo "$dir"
    exit 0
fi

mkdir -p "$dir/lib" "$dir/src"
target="$dir/target"
echo "deploy/zenohd.sh: building zenohd $version and its plugins in $dir (several minutes)" >&2
cargo install zenohd --version "=$version" --locked --root "$dir" --target-dir "$target" --quiet >&2

# The plugins' sources, as published: fetched through cargo, unpacked here.
fetch="$dir/fetch"
mkdir -p "$fetch/src"
touch "$fetch/src/lib.rs"
{
    echo '[package]'
    echo 'name = "cis-zenohd-fetch"'
    echo 'version = "0.0.0"'
    echo 'edition = "2021"'
    echo '[dependencies]'
    for plugin in "${plugins[@]}"; do echo "$plugin = \"=$version\""; done
} > "$fetch/Cargo.toml"
cargo fetch --quiet --manifest-path "$fetch/Cargo.toml" >&2
for plugin in "${plugins[@]}"; do
    crate=$(ls "${CARGO_HOME:-$HOME/.cargo}"/registry/cache/*/"$plugin-$version.crate" | head -n 1)
    tar -xzf "$crate" -C "$dir/src"
    # Shares the router's target directory: the common dependencies build once.
    cargo build --release --lib --locked --quiet \
        --manifest-path "$dir/src/$plugin-$version/Cargo.toml" --target-dir "$target" >&2
    cp "$target/release/lib${plugin//-/_}.so" "$dir/lib/"
done
# The build tree is large and not needed to run.
rm -rf "$target" "$fetch"
complete || { echo "deploy/zenohd.sh: the build did not produce every file in $dir" >&2; exit 1; }
echo "$dir"
