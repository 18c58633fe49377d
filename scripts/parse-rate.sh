#!/usr/bin/env bash
# How many lines of a command file the language takes: each line goes through `higher oracle
# check` (exit 2: it does not parse). Prints one JSON object: the file, its lines, how many parse,
# and each refused line with the parser's error. Usage: bash scripts/parse-rate.sh FILE...
set -euo pipefail
cd "$(dirname "$0")/.."
higher=./build/higher
[ -x "$higher" ] || { echo "parse-rate: $higher is missing; run bash scripts/build.sh" >&2; exit 2; }
[ $# -gt 0 ] || { echo "usage: bash scripts/parse-rate.sh FILE..." >&2; exit 2; }
for file in "$@"; do
  [ -f "$file" ] || { echo "parse-rate: $file: no such file" >&2; exit 2; }
  refused=$(mktemp)
  lines=0
  parsed=0
  while IFS= read -r line || [ -n "$line" ]; do
    [ -z "$line" ] && continue
    lines=$((lines + 1))
    status=0
    error=$("$higher" oracle check --seed 1 "$line" 2>&1 >/dev/null) || status=$?
    if [ "$status" -eq 2 ]; then printf '%s\t%s\n' "$line" "$error" >> "$refused"; else parsed=$((parsed + 1)); fi
  done < "$file"
  /usr/bin/python3 - "$file" "$lines" "$parsed" "$refused" <<'PY'
import json, sys
file, lines, parsed, refused = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
rows = [line.rstrip("\n").split("\t", 1) for line in open(refused, encoding="utf-8", errors="replace")]
print(json.dumps({"file": file, "lines": lines, "parsed": parsed,
                  "refused": [{"command": r[0], "error": r[1] if len(r) > 1 else ""} for r in rows]}))
PY
  rm -f "$refused"
done
