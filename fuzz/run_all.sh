#!/usr/bin/env bash
# Fuzz every target (or the ones named) for SECONDS each, one after the other,
# at low priority, and append a line per target to logs/summary.tsv: executions,
# coverage (libFuzzer's cov and ft), corpus size and the outcome.
#   fuzz/run_all.sh [SECONDS] [TARGET...]        (default 3600 s, all targets)
# New inputs go to fuzz/work/TARGET (not committed); crashes to
# fuzz/artifacts/TARGET. Needs `cargo install cargo-fuzz` and a nightly toolchain.
set -uo pipefail
cd "$(dirname "$0")"
secs=${1:-3600}
shift || true
if [ $# -gt 0 ]; then targets=("$@"); else mapfile -t targets < <(cargo +nightly fuzz list); fi
mkdir -p logs work
[ -f logs/summary.tsv ] || printf 'target\tseconds\texecs\texecs_per_s\tcov\tft\tcorpus\toutcome\tfinished_utc\n' > logs/summary.tsv
dict_for() {
    case "$1" in
        dataset_leapbin) echo dict/leapbin.dict ;;
        mcap_import) echo dict/mcap.dict ;;
        cdr_*) echo dict/cdr.dict ;;
        damage_notation) echo dict/damage.dict ;;
        *) [ -f "dict/$1.dict" ] && echo "dict/$1.dict" ;;
    esac
}
# -s none: no AddressSanitizer (the parsers are safe Rust; it halves build and
# run time on a small machine); -a: debug assertions, so overflows panic.
nice -n 10 cargo +nightly fuzz build -s none -a >/dev/null 2>&1 || { echo "build failed"; exit 1; }
for t in "${targets[@]}"; do
    mkdir -p "work/$t"
    d=$(dict_for "$t")
    log="logs/$t.log"
    nice -n 10 cargo +nightly fuzz run -s none -a "$t" "work/$t" "corpus/$t" -- \
        -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
        ${d:+-dict=$d} >"$log" 2>&1
    rc=$?
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$')
    rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$')
    last=$(grep -E '#[0-9]+.*cov: [0-9]+ ft: [0-9]+' "$log" | tail -1)
    cov=$(sed -n 's/.*cov: \([0-9]*\).*/\1/p' <<<"$last")
    ft=$(sed -n 's/.*ft: \([0-9]*\).*/\1/p' <<<"$last")
    corp=$(sed -n 's/.*corp: \([0-9]*\/[0-9]*[a-zA-Z]*\).*/\1/p' <<<"$last")
    if [ $rc -eq 0 ]; then outcome=clean; else outcome="finding (rc $rc, see $log and artifacts/$t)"; fi
    printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$t" "$secs" "${execs:-?}" "${rate:-?}" "${cov:-?}" "${ft:-?}" "${corp:-?}" "$outcome" "$(date -u +%FT%TZ)" >> logs/summary.tsv
    echo "$t: $outcome"
done
