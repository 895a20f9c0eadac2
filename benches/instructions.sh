#!/usr/bin/env bash
# The instruction-count gate (benches/README.md):
#
#   benches/instructions.sh              run benches/instructions.rs under callgrind and compare
#                                        with benches/baseline/instructions.json (exit 1 when a
#                                        count rose more than 5 %)
#   benches/instructions.sh --refresh    run it and rewrite the baseline (commit it, with why)
#   benches/instructions.sh --threshold P   another threshold, in percent
#
# Needs valgrind (Debian: apt-get install valgrind) and python3; installs the gungraun-runner
# matching the gungraun library in Cargo.lock with `cargo install` when it is missing.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

mode=compare
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --refresh) mode=refresh ;;
    --threshold) extra+=(--threshold "$2"); shift ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "unknown option '$1' (allowed: --refresh, --threshold PCT, --help)" >&2; exit 2 ;;
  esac
  shift
done

if ! command -v valgrind >/dev/null 2>&1; then
  echo "valgrind is missing: install it (Debian: apt-get install valgrind)" >&2
  exit 2
fi

# The runner must be the library's exact version (the library refuses another runner).
version=$(awk '/^name = "gungraun"$/ { getline; gsub(/[^0-9.]/, ""); print; exit }' Cargo.lock)
if [ -z "$version" ]; then
  echo "gungraun is not in Cargo.lock" >&2
  exit 2
fi
runner="${GUNGRAUN_RUNNER:-$(command -v gungraun-runner || true)}"
if [ -z "$runner" ] || [ "$("$runner" --version 2>/dev/null | awk '{print $2}')" != "$version" ]; then
  echo "== cargo install gungraun-runner --version $version --locked"
  cargo install gungraun-runner --version "$version" --locked
  runner="$(command -v gungraun-runner || echo "${CARGO_HOME:-$HOME/.cargo}/bin/gungraun-runner")"
fi
export GUNGRAUN_RUNNER="$runner"

target_dir=$(cargo metadata --no-deps --format-version 1 | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')
summary="$target_dir/instructions.jsonl"
echo "== cargo bench --bench instructions (under callgrind)"
cargo bench --bench instructions -- --output-format=json >"$summary"
python3 benches/instructions_gate.py "$mode" "$summary" "${extra[@]}"
