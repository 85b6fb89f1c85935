#!/usr/bin/env bash
# Runs every fuzz target for SECONDS (default 600) each, one after another, seeding each
# corpus with small valid files, and prints a line of figures per target.
# Needs the nightly toolchain and cargo-fuzz: `cargo install cargo-fuzz`.
set -u
cd "$(dirname "$0")"
secs=${1:-600}
targets=${TARGETS:-"ply pcd off obj stl xyz npy transform model"}
python3 make-seeds.py
mkdir -p corpus logs
for t in $targets; do
  mkdir -p "corpus/$t"
  if [ -d "seeds/$t" ]; then cp -n seeds/$t/* "corpus/$t/" 2>/dev/null; fi
  cargo +nightly fuzz run "$t" "corpus/$t" -- -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048 -timeout=10 >"logs/$t.log" 2>&1
  rc=$?
  stats=$(grep -E "^#[0-9]+.*(DONE|pulse)" "logs/$t.log" | tail -1)
  crashes=$(ls artifacts/$t 2>/dev/null | wc -l)
  echo "$t: exit $rc; $stats; artifacts: $crashes"
done
