#!/usr/bin/env bash
# How long the web console's pages take on the demo's data: runs `gonio demo --serve`, signs
# in as a browser does (the sign-in form's CSRF cookie, then the session cookie) and times each
# page and figure with curl, the median of 5, in milliseconds. Ends the demo's service after.
#
#   scripts/console-page-times.sh [path/to/gonio]
set -euo pipefail
GONIO=${1:-target/release/gonio}
dir=$(mktemp -d)
jar="$dir/cookies"
out="$dir/demo.out"
"$GONIO" demo --serve --dir "$dir/demo" >"$out" 2>&1 &
demo=$!
trap 'kill -INT $demo 2>/dev/null; wait $demo 2>/dev/null; rm -rf "$dir"' EXIT
until grep -q "the web console:" "$out"; do
    kill -0 $demo 2>/dev/null || { cat "$out" >&2; exit 1; }
    sleep 1
done
line=$(grep "the web console:" "$out")
base=$(sed -E 's/.*the web console: ([^ ]*)\/ .*/\1/' <<<"$line")
token=$(sed -E 's/.*sign in with ([^)]*)\).*/\1/' <<<"$line")
csrf=$(curl -s -c "$jar" -b "$jar" "$base/sign-in" | sed -nE 's/.*name="csrf" value="([0-9a-f]+)".*/\1/p')
curl -s -o /dev/null -c "$jar" -b "$jar" --data-urlencode "token=$token" \
    --data-urlencode "csrf=$csrf" --data-urlencode "next=/" "$base/sign-in"
median() { sort -n | sed -n 3p; }
time_page() {
    for _ in 1 2 3 4 5; do
        curl -s -o /dev/null -b "$jar" -w '%{time_total}\n' "$base$1"
    done | median | awk '{printf "%.1f", $1 * 1000}'
}
scan=$(curl -s -b "$jar" "$base/v1/scans" | grep -oE '"id":[0-9]+' | head -n1 | cut -d: -f2)
file=$(curl -s -b "$jar" "$base/files" | grep -oE 'href="/files/[0-9]+"' | head -n1 | grep -oE '[0-9]+')
echo "| page | ms (median of 5) |"
echo "|---|---:|"
for p in / /scans "/scans/$scan" /samples /plans /models /models/1 /files "/files/$file" \
    "/viewer?file=$file" /certificates \
    "/console/scans/$scan/points?after=0" \
    "/console/figures/hemisphere.png?file=$file&component=tf&theta_n=30&phi=0" \
    "/console/figures/totals.png?file=$file&component=tf"; do
    echo "| \`$p\` | $(time_page "$p") |"
done
