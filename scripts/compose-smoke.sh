#!/usr/bin/env bash
# The Dask deployment end to end: docker/compose.yaml (scheduler, 2 workers, service) runs a small
# study, and the same study on a plain container (the local process pool) must give the same
# result. Re-runnable (it removes its own project and containers first and at the end).
#
# Environment (all optional):
#   IMAGE        the image to run (dropperlife:smoke; built by scripts/docker-smoke.sh when absent)
#   COMPOSE_PORT loopback port of the compose service (18100); the plain container uses +1
#   COMPOSE_JOB_TIMEOUT  seconds to wait for each study (600)
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
IMAGE=${IMAGE:-dropperlife:smoke}
PORT=${COMPOSE_PORT:-18100}
PLAIN_PORT=$((PORT + 1))
JOB_TIMEOUT=${COMPOSE_JOB_TIMEOUT:-600}
PROJECT=dropperlife-compose-smoke
PLAIN=dropperlife-compose-smoke-plain
WORK=$(mktemp -d "${TMPDIR:-/tmp}/dropperlife-compose.XXXXXX")
T0=$(date +%s)

if docker compose version >/dev/null 2>&1; then COMPOSE=(docker compose); else COMPOSE=(docker-compose); fi
compose() { DROPPERLIFE_IMAGE=$IMAGE DROPPERLIFE_PORT=$PORT "${COMPOSE[@]}" -p "$PROJECT" -f "$ROOT/docker/compose.yaml" "$@"; }
step() { printf '\n==> %s\n' "$*"; }
ok() { printf '    ok: %s\n' "$*"; }
fail() {
    printf '\nFAILED: %s\n' "$*" >&2
    exit 1
}
cleanup() {
    local rc=$?
    set +e
    if [ "$rc" != 0 ]; then compose logs --tail 30 >&2 2>&1; fi
    compose down -v --remove-orphans >/dev/null 2>&1
    docker rm -f "$PLAIN" >/dev/null 2>&1
    rm -rf "$WORK"
    if [ "$rc" = 0 ]; then printf '\nCOMPOSE SMOKE PASSED in %ss\n' $(($(date +%s) - T0)); else printf '\nCOMPOSE SMOKE FAILED (exit %s)\n' "$rc" >&2; fi
}
trap cleanup EXIT

step "Image $IMAGE"
if ! docker image inspect "$IMAGE" >/dev/null 2>&1; then
    IMAGE=$IMAGE SMOKE_SKIP_ASSESSMENT=1 bash "$ROOT/scripts/docker-smoke.sh" || fail "building the image failed"
fi
ok "$(docker image inspect -f '{{.Id}}' "$IMAGE" | cut -c1-19)"

step "Compose up: scheduler, 2 workers, service on 127.0.0.1:$PORT"
compose down -v --remove-orphans >/dev/null 2>&1 || true
docker rm -f "$PLAIN" >/dev/null 2>&1 || true
compose up -d --scale worker=2 >/dev/null 2>&1 || fail "compose up failed"
docker run -d --name "$PLAIN" -p "127.0.0.1:$PLAIN_PORT:8000" "$IMAGE" >/dev/null || fail "the plain container did not start"
ready=
for _ in $(seq 180); do
    body=$(curl -s "http://127.0.0.1:$PORT/ready" || true)
    if python3 -c 'import json, sys; j = json.loads(sys.argv[1]); sys.exit(0 if j["dask"]["workers"] == 2 and j["status"] == "ready" else 1)' "$body" 2>/dev/null; then
        ready=1 && break
    fi
    sleep 1
done
[ -n "$ready" ] || fail "the compose service never reported Dask ready with 2 workers (last: $body)"
ok "ready: $body"

STUDY='{"line": {"n_spans": 3}, "speeds_kmh": [230, 260], "traffic": {"trains_per_day": 50}, "options": {"droppers": {"spans": [2, 2]}, "ensemble": {"members": 2, "seed": 5}}}'
run_study() { # run_study PORT OUT: submit, wait, write the finished job's JSON to OUT
    local url=http://127.0.0.1:$1 id status deadline
    id=$(curl -s -H 'content-type: application/json' -d "$STUDY" "$url/v1/studies" | python3 -c 'import json, sys; print(json.load(sys.stdin)["id"])')
    deadline=$(($(date +%s) + JOB_TIMEOUT))
    while :; do
        curl -s "$url/v1/studies/$id" >"$2"
        status=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["status"])' "$2")
        case $status in succeeded) return 0 ;; failed | cancelled) fail "study on :$1 $status: $(cat "$2")" ;; esac
        [ "$(date +%s)" -lt "$deadline" ] || fail "study on :$1 not done in ${JOB_TIMEOUT}s"
        sleep 2
    done
}
step "The same study on Dask (compose) and on the local pool (plain container)"
ts=$(date +%s)
run_study "$PORT" "$WORK/dask.json" &
dask_pid=$!
run_study "$PLAIN_PORT" "$WORK/pool.json"
wait "$dask_pid" || fail "the Dask study failed"
ok "both succeeded in $(($(date +%s) - ts))s"
python3 - "$WORK/dask.json" "$WORK/pool.json" <<'PY' || fail "the Dask result differs from the local pool's"
import json, sys
dask, pool = (json.load(open(p))["result"] for p in sys.argv[1:])
assert dask.pop("executor") == "dask" and pool.pop("executor") == "local", "executors"
assert dask == pool, "results differ"
print("    ok: identical results (every case, dropper and life), executor dask against local")
PY
