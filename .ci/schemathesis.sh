#!/usr/bin/env bash
# Schema-driven fuzzing of the robot API: Schemathesis, installed from PyPI into a throwaway
# virtual environment, against a real `ibps teach` on 127.0.0.1 with a fresh database. It checks
# that no request gets a 5xx and that every status code, content type and response body is the
# one /api/openapi.json documents, operation by operation and in stateful sequences (create a
# session, demonstrate, judge, undo, export, delete). Bounded in examples and in time.
#
# Usage: bash .ci/schemathesis.sh   (needs python3 with venv, and cargo)
# Exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."

VERSION=4.32.5
MAX_EXAMPLES=${SCHEMATHESIS_MAX_EXAMPLES:-25}
MAX_TIME=${SCHEMATHESIS_MAX_TIME:-150}

work=$(mktemp -d)
pid=
cleanup() {
  if [ -n "$pid" ]; then kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT

python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --disable-pip-version-check "schemathesis==$VERSION"

cargo build --quiet -p ibps-cli
bin=target/debug/ibps
# The files exist before the server starts: the shell opens a background job's redirections in
# the child, so without this the first read below can come before the file is there.
: >"$work/server.out"
: >"$work/server.err"
"$bin" teach --port 0 --db "$work/teach.db" >"$work/server.out" 2>"$work/server.err" &
pid=$!
url=
for _ in $(seq 1 100); do
  url=$(sed -n 's/^ibps teach: serving \(http:[^ #]*\).*/\1/p' "$work/server.out" | head -n 1 || true)
  [ -n "$url" ] && break
  sleep 0.1
done
if [ -z "$url" ]; then
  echo "schemathesis.sh: ibps teach did not start" >&2
  cat "$work/server.err" >&2
  exit 1
fi
echo "schemathesis.sh: fuzzing ${url}api (Schemathesis $VERSION, at most $MAX_EXAMPLES examples an operation, ${MAX_TIME} s)"

start=$(date +%s)
status=0
PYTHONPATH=.ci SCHEMATHESIS_HOOKS=schemathesis_hooks "$work/venv/bin/schemathesis" run \
  "${url}api/openapi.json" \
  --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance \
  --phases examples,coverage,fuzzing,stateful \
  --max-examples "$MAX_EXAMPLES" \
  --max-time "$MAX_TIME" \
  --request-timeout 30 \
  --seed 1 \
  --workers 2 \
  --no-color || status=$?
echo "schemathesis.sh: finished in $(( $(date +%s) - start )) s with status $status"
if [ "$status" -ne 0 ]; then
  echo "--- server's standard error (last 40 lines) ---" >&2
  tail -n 40 "$work/server.err" >&2
fi
exit "$status"
