#!/usr/bin/env bash
# Schemathesis (every check) against a real `phevlab serve` on loopback, once with the submit
# token and once with the worker token; exits non-zero on any failure. .ci/run runs it.
#   scripts/schemathesis.sh <phevlab binary> [examples per operation, default 30]
# Needs `st` (pip install schemathesis) on the PATH or in $ST.
set -euo pipefail
BIN="${1:?usage: scripts/schemathesis.sh <phevlab binary> [examples]}"
EXAMPLES="${2:-30}"
ST="${ST:-st}"
HERE="$(cd "$(dirname "$0")/.." && pwd)"
DIR="$(mktemp -d)"
cleanup() { [ -n "${PID:-}" ] && kill "$PID" 2>/dev/null; rm -rf "$DIR"; }
trap cleanup EXIT
export PHEVLAB_SUBMIT_TOKEN="st-submit-$RANDOM$RANDOM" PHEVLAB_WORKER_TOKEN="st-worker-$RANDOM$RANDOM"
RUST_LOG=error "$BIN" serve --db "$DIR/q.sqlite" --listen 127.0.0.1:0 > "$DIR/serve.out" 2>&1 &
PID=$!
for _ in $(seq 1 100); do grep -q 'http://' "$DIR/serve.out" 2>/dev/null && break; sleep 0.1; done
URL="$(grep -o 'http://[0-9.:]*' "$DIR/serve.out" | head -1)"
[ -n "$URL" ] || { echo "phevlab serve did not start:"; cat "$DIR/serve.out"; exit 1; }
# Schemathesis keeps a cache in its working folder: keep it in the scratch folder.
cd "$DIR"
status=0
for token in "$PHEVLAB_SUBMIT_TOKEN" "$PHEVLAB_WORKER_TOKEN"; do
    role=$([ "$token" = "$PHEVLAB_SUBMIT_TOKEN" ] && echo submit || echo worker)
    echo "== schemathesis, $role token, $EXAMPLES examples per operation, all checks"
    if ! "$ST" --config-file "$HERE/tests/schemathesis.toml" run "$URL/v1/openapi.json" \
        -H "Authorization: Bearer $token" --checks all --max-examples "$EXAMPLES" \
        --seed 14 --no-color --request-timeout 40; then
        status=1
    fi
    kill -0 "$PID" || { echo "the coordinator died"; exit 1; }
done
python3 -c 'import sys, urllib.request; urllib.request.urlopen(sys.argv[1], timeout=5).read()' \
    "$URL/healthz" || { echo "the coordinator stopped answering"; exit 1; }
echo "schemathesis: $([ $status = 0 ] && echo 'no failures' || echo 'FAILURES above'); coordinator up"
exit $status
