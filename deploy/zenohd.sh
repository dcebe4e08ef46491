#!/usr/bin/env bash
# Builds the Zenoh router (zenohd) and its REST and storage-manager plugins
# at the workspace's zenoh version, with this toolchain, into a cache
# directory; prints that directory (bin/zenohd, lib/libzenoh_plugin_*.so).
# Idempotent: a complete build is reused.
#
#   bash deploy/zenohd.sh            # -> ~/.cache/cis/zenohd-<version>-rustc-<version>
#   CIS_ZENOHD_DIR=/opt/zenohd bash deploy/zenohd.sh
#
# zenohd refuses a plugin whose zenoh differs from its own (version,
# toolchain, enabled features). So the three are built from their own
# published sources, side by side in one throw-away workspace (as
# upstream builds them): one resolution, zenoh compiled once with one
# feature set. zenohd's published Cargo.lock pins what it pins; the
# plugins' extra dependencies resolve beside it.
set -euo pipefail
cd "$(dirname "$0")/.."

version=$(awk '/^name = "zenoh"$/ { getline; gsub(/"/, "", $3); print $3; exit }' Cargo.lock)
[ -n "$version" ] || { echo "deploy/zenohd.sh: no zenoh package in Cargo.lock" >&2; exit 1; }
rustc_version=$(rustc --version | awk '{ print $2 }')
dir=${CIS_ZENOHD_DIR:-$HOME/.cache/cis/zenohd-$version-rustc-$rustc_version}
crates=(zenohd zenoh-plugin-rest zenoh-plugin-storage-manager)
plugins=(zenoh_plugin_rest zenoh_plugin_storage_manager)

complete() {
    [ -x "$dir/bin/zenohd" ] || return 1
    for plugin in "${plugins[@]}"; do
        [ -f "$dir/lib/lib$plugin.so" ] || return 1
    done
}

if complete; then
    echo "$dir"
    exit 0
fi

echo "deploy/zenohd.sh: building zenohd $version and its plugins into $dir (several minutes)" >&2
build="$dir/build"
rm -rf "$build"
mkdir -p "$build/fetch/src" "$dir/bin" "$dir/lib"

# The published sources, fetched through cargo.
touch "$build/fetch/src/lib.rs"
{
    printf '[package]\nname = "cis-zenohd-fetch"\nversion = "0.0.0"\nedition = "2021"\n[dependencies]\n'
    for crate in "${crates[@]}"; do echo "$crate = \"=$version\""; done
} > "$build/fetch/Cargo.toml"
cargo fetch --quiet --manifest-path "$build/fetch/Cargo.toml" >&2
# The transports the project's configs use, and no others: with the
# defaults off, this member's zenoh features are the only ones beyond
# what zenohd and the plugins ask for themselves (one resolution, so one
# feature set for all three).
mkdir -p "$build/cis-zenoh-features/src"
touch "$build/cis-zenoh-features/src/lib.rs"
{
    printf '[package]\nname = "cis-zenoh-features"\nversion = "0.0.0"\nedition = "2021"\n[dependencies]\n'
    echo "zenoh = { version = \"=$version\", default-features = false, features = [\"transport_tcp\", \"transport_tls\"] }"
} > "$build/cis-zenoh-features/Cargo.toml"
members=("\"cis-zenoh-features\"")
for crate in "${crates[@]}"; do
    archive=$(ls "${CARGO_HOME:-$HOME/.cargo}"/registry/cache/*/"$crate-$version.crate" | head -n 1)
    tar -xzf "$archive" -C "$build"
    members+=("\"$crate-$version\"")
done
(IFS=,; printf '[workspace]\nresolver = "2"\nmembers = [%s]\n' "${members[*]}") > "$build/Cargo.toml"
cp "$build/zenohd-$version/Cargo.lock" "$build/Cargo.lock"

cargo build --release --workspace --quiet --manifest-path "$build/Cargo.toml" \
    --no-default-features \
    --features zenoh-plugin-rest/dynamic_plugin,zenoh-plugin-storage-manager/dynamic_plugin \
    --target-dir "$build/target" >&2
cp "$build/target/release/zenohd" "$dir/bin/"
for plugin in "${plugins[@]}"; do
    cp "$build/target/release/lib$plugin.so" "$dir/lib/"
done
# The build tree is large and not needed to run.
rm -rf "$build"
complete || { echo "deploy/zenohd.sh: the build did not produce every file in $dir" >&2; exit 1; }
echo "$dir"
