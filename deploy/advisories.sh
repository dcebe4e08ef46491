#!/usr/bin/env bash
# Supply-chain check, offline: cargo-deny (advisories, licences, bans,
# sources; see deny.toml) on Cargo.lock and core/fuzz/Cargo.lock against the
# stored snapshot of the RustSec advisory database. Fails on a vulnerability.
#
#   bash deploy/advisories.sh [SNAPSHOT_DIR]     (default ../shared/advisory-db)
#
# cargo-deny opens its database only as a git repository (it takes the
# database's age from the checkout), and the snapshot is a plain tree
# without history (and read-only in CI). So the script copies it into a
# temporary git repository with one commit dated as the snapshot's source
# commit, under the directory name cargo-deny derives from its default
# database URL, and runs cargo-deny with --offline (no fetch).
set -euo pipefail
cd "$(dirname "$0")/.."

DENY_VERSION=0.20.2
SNAPSHOT=${1:-../shared/advisory-db}
if [ ! -d "$SNAPSHOT/crates" ]; then
    echo "advisories: no advisory database at $SNAPSHOT (expected its crates/ folder)" >&2
    exit 2
fi

if [ "$(cargo deny --version 2>/dev/null || true)" != "cargo-deny $DENY_VERSION" ]; then
    started=$(date +%s)
    nice cargo install --locked --quiet cargo-deny --version "$DENY_VERSION"
    echo "advisories: installed cargo-deny $DENY_VERSION in $(( $(date +%s) - started )) s"
fi

# The snapshot's date, from the SNAPSHOT note beside it ("committed YYYY-MM-DD").
date=$(grep -o 'committed [0-9-]*' "$SNAPSHOT.SNAPSHOT" 2>/dev/null | cut -d' ' -f2 || true)
if [ -z "$date" ]; then
    echo "advisories: $SNAPSHOT.SNAPSHOT names no commit date" >&2
    exit 2
fi

root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
# cargo-deny's directory name for its default database URL.
db="$root/advisory-db-3157b0e258782691"
cp -r "$SNAPSHOT" "$db"
chmod -R u+w "$db"
export GIT_AUTHOR_DATE="${date}T00:00:00Z" GIT_COMMITTER_DATE="${date}T00:00:00Z"
git -C "$db" init --quiet
git -C "$db" add --all
git -C "$db" -c user.name=snapshot -c user.email=snapshot@localhost \
    commit --quiet --message "advisory-db snapshot of $date"
# cargo-deny also counts .git/HEAD's mtime as a fetch time: make it the
# snapshot's date too, so the staleness check sees the database's real age.
touch -d "$date" "$db/.git/HEAD"
echo "advisories: RustSec snapshot of $date"

export CIS_ADVISORY_DB_ROOT="$root"
status=0
for manifest in Cargo.toml core/fuzz/Cargo.toml; do
    # The crates themselves come from the registry (cargo-deny then reads
    # the graph offline); only the advisory database is the snapshot.
    cargo fetch --locked --quiet --manifest-path "$manifest"
    echo "advisories: cargo deny check on $manifest"
    cargo deny --locked --offline --manifest-path "$manifest" --config deny.toml check || status=1
done
exit $status
