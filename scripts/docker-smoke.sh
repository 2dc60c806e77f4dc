#!/usr/bin/env bash
# Build the dropperlife image and check it end to end on this machine:
#   Docker (installed and started if missing) -> base image -> build -> container (loopback port,
#   named volume for /data) -> healthy -> /health, /v1/presets, POST /v1/fatigue -> one small
#   assessment (submit, poll, droppers table, life plot) -> stop and remove.
# Exit 0 only if every step worked. Re-runnable: it replaces its own container and volume.
#
# Environment (all optional):
#   BASE_IMAGE          base image for the build; default python:3.12-slim when it is present or
#                       can be pulled, else local/debian:bookworm (made here with debootstrap)
#   IMAGE               tag of the built image                       (dropperlife:smoke)
#   SMOKE_PORT          loopback port published for the container    (18000)
#   SMOKE_NAME          container name, also the volume's name stem  (dropperlife-smoke)
#   SMOKE_HOST_CA       CA bundle copied into the build for pip behind a TLS proxy
#                       (/etc/ssl/certs/ca-certificates.crt; empty: copy none)
#   SMOKE_HEALTH_TIMEOUT  seconds to wait for the container to be healthy   (120)
#   SMOKE_JOB_TIMEOUT     seconds to wait for the assessment to finish       (300)
#   SMOKE_SKIP_ASSESSMENT=1  stop after the quick endpoints
#   SMOKE_KEEP=1        leave the container and its volume running at the end
#   SMOKE_BUILD_ARGS    extra arguments for docker build (e.g. --no-cache)
#   SMOKE_KEEP_STAGES=1 keep the build stages' untagged images (the classic builder's cache)
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
IMAGE=${IMAGE:-dropperlife:smoke}
BASE_IMAGE=${BASE_IMAGE:-}
DEFAULT_BASE=python:3.12-slim
LOCAL_BASE=local/debian:bookworm
PORT=${SMOKE_PORT:-18000}
NAME=${SMOKE_NAME:-dropperlife-smoke}
VOLUME=${NAME}-data
HOST_CA=${SMOKE_HOST_CA-/etc/ssl/certs/ca-certificates.crt}
HEALTH_TIMEOUT=${SMOKE_HEALTH_TIMEOUT:-120}
JOB_TIMEOUT=${SMOKE_JOB_TIMEOUT:-300}
SKIP_ASSESSMENT=${SMOKE_SKIP_ASSESSMENT:-0}
KEEP=${SMOKE_KEEP:-0}
CA_COPY=$ROOT/docker/ca-certificates/smoke-host-ca.crt
URL=http://127.0.0.1:$PORT
T0=$(date +%s.%N)
STARTED_CONTAINER=0

# One run at a time: runs share the CA copy, the container name and the port.
exec 9>"${TMPDIR:-/tmp}/dropperlife-smoke.lock"
flock -n 9 || { echo "another docker-smoke.sh run is in progress; try again when it ends" >&2; exit 1; }
WORK=$(mktemp -d "${TMPDIR:-/tmp}/dropperlife-smoke.XXXXXX")

step() { printf '\n==> %s\n' "$*"; }
ok() { printf '    ok: %s\n' "$*"; }
info() { printf '    %s\n' "$*"; }
fail() {
    printf '\nFAILED: %s\n' "$*" >&2
    exit 1
}
elapsed() { python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$1" "$(date +%s.%N)"; }

cleanup() {
    local rc=$?
    set +e
    rm -f "$CA_COPY" # never leave the host's CA bundle in the work tree
    if [ "$STARTED_CONTAINER" = 1 ] && [ "$KEEP" != 1 ]; then
        if [ "$rc" != 0 ] && docker container inspect "$NAME" >/dev/null 2>&1; then
            printf '\n--- last lines of the container log ---\n' >&2
            docker logs --tail 40 "$NAME" 2>&1 | sed 's/^/    /' >&2
        fi
        docker rm -f "$NAME" >/dev/null 2>&1
        docker volume rm -f "$VOLUME" >/dev/null 2>&1
    fi
    rm -rf "$WORK"
    if [ "$rc" = 0 ]; then
        printf '\nSMOKE PASSED in %ss\n' "$(elapsed "$T0")"
    else
        printf '\nSMOKE FAILED (exit %s) after %ss\n' "$rc" "$(elapsed "$T0")" >&2
    fi
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

need_root() { [ "$(id -u)" = 0 ] || fail "$1 needs root (run this script as root, or do it by hand)"; }
apt_install() { # apt_install PACKAGE...: quietly, non-interactively
    need_root "installing $*"
    info "installing $* with apt"
    export DEBIAN_FRONTEND=noninteractive NEEDRESTART_SUSPEND=1
    { apt-get update -qq && apt-get install -y -qq "$@"; } >"$WORK/apt.log" 2>&1 ||
        { tail -20 "$WORK/apt.log" >&2; fail "apt-get install $* failed"; }
}

# --- HTTP helpers (curl on the host; JSON read with python3) ----------------------------------
# http METHOD PATH [JSON]: sets CODE, writes the body to $WORK/body and the headers to $WORK/headers
http() {
    local method=$1 path=$2 data=${3-}
    local args=(-sS --noproxy '*' --max-time 30 -X "$method" -o "$WORK/body" -D "$WORK/headers" -w '%{http_code}')
    [ -n "$data" ] && args+=(-H 'Content-Type: application/json' --data "$data")
    CODE=$(curl "${args[@]}" "$URL$path" 2>"$WORK/curl.err") || CODE=000
}
# json EXPR: evaluate a Python expression on the last body, bound to `j`
json() { python3 -c "import json,sys; j=json.load(open(sys.argv[1])); print($1)" "$WORK/body"; }
expect() { # expect CODE WHAT
    [ "$CODE" = "$1" ] && return 0
    info "body: $(head -c 600 "$WORK/body" 2>/dev/null) $(cat "$WORK/curl.err" 2>/dev/null)"
    fail "$2: expected HTTP $1, got $CODE"
}

# --- 1. Docker --------------------------------------------------------------------------------
step "Docker daemon"
command -v curl >/dev/null || apt_install curl
command -v python3 >/dev/null || fail "python3 is needed on the host (JSON checks)"
if docker info >/dev/null 2>&1; then
    ok "a daemon answers ($(docker version -f '{{.Server.Version}}' 2>/dev/null))"
else
    command -v dockerd >/dev/null || apt_install docker.io
    if ! docker info >/dev/null 2>&1; then
        need_root "starting dockerd"
        info "starting dockerd in the background (log: /var/log/dockerd-smoke.log)"
        # 9>&-: the daemon must not inherit this run's lock (it would hold it after the run ends)
        setsid nohup dockerd >/var/log/dockerd-smoke.log 2>&1 </dev/null 9>&- &
        for _ in $(seq 60); do
            docker info >/dev/null 2>&1 && break
            sleep 1
        done
        docker info >/dev/null 2>&1 || { tail -20 /var/log/dockerd-smoke.log >&2; fail "dockerd did not come up in 60 s"; }
    fi
    ok "daemon $(docker version -f '{{.Server.Version}}') up"
fi

# --- 2. Base image ----------------------------------------------------------------------------
step "Base image"
make_local_base() {
    need_root "debootstrap"
    command -v debootstrap >/dev/null || apt_install debootstrap
    local mirror rootfs
    # the Debian mirror apt uses on this host
    mirror=$( (grep -hE '^URIs:' /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '{print $2}'
        grep -hE '^deb ' /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null | awk '{print $2}') |
        grep -E '/debian/?$' | head -1) || true
    mirror=${mirror:-http://deb.debian.org/debian}
    rootfs=$WORK/rootfs
    info "debootstrap --variant=minbase bookworm from $mirror"
    debootstrap --variant=minbase bookworm "$rootfs" "$mirror" >"$WORK/debootstrap.log" 2>&1 ||
        { tail -20 "$WORK/debootstrap.log" >&2; fail "debootstrap failed"; }
    rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
    tar -C "$rootfs" -c . | docker import \
        --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'CMD ["bash"]' - "$LOCAL_BASE" >/dev/null
    rm -rf "$rootfs"
    ok "made $LOCAL_BASE"
}
if [ -n "$BASE_IMAGE" ]; then
    if ! docker image inspect "$BASE_IMAGE" >/dev/null 2>&1; then
        if [ "$BASE_IMAGE" = "$LOCAL_BASE" ]; then make_local_base; else
            docker pull "$BASE_IMAGE" || fail "cannot pull BASE_IMAGE=$BASE_IMAGE"
        fi
    fi
    ok "BASE_IMAGE=$BASE_IMAGE (given)"
elif docker image inspect "$DEFAULT_BASE" >/dev/null 2>&1 || timeout 45 docker pull -q "$DEFAULT_BASE" >/dev/null 2>&1; then
    BASE_IMAGE=$DEFAULT_BASE
    ok "$BASE_IMAGE"
else
    info "$DEFAULT_BASE cannot be pulled here; using $LOCAL_BASE instead"
    docker image inspect "$LOCAL_BASE" >/dev/null 2>&1 || make_local_base
    BASE_IMAGE=$LOCAL_BASE
    ok "$BASE_IMAGE"
fi

# --- 3. Build ---------------------------------------------------------------------------------
step "Build $IMAGE (classic builder, BASE_IMAGE=$BASE_IMAGE)"
if [ -n "$HOST_CA" ]; then
    [ -r "$HOST_CA" ] || fail "SMOKE_HOST_CA=$HOST_CA is not readable"
    cp "$HOST_CA" "$CA_COPY"
    info "copied $HOST_CA into docker/ca-certificates/ for the build (removed afterwards)"
fi
previous=$(docker image inspect -f '{{.Id}}' "$IMAGE" 2>/dev/null || true)
tb=$(date +%s.%N)
# shellcheck disable=SC2086 # SMOKE_BUILD_ARGS is a list of words
REVISION=$(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo unknown)
VERSION=$(python3 -c 'import sys, tomllib; print(tomllib.load(open(sys.argv[1], "rb"))["project"]["version"])' "$ROOT/pyproject.toml")
if ! DOCKER_BUILDKIT=0 docker build --build-arg "BASE_IMAGE=$BASE_IMAGE" --build-arg "VERSION=$VERSION" \
    --build-arg "REVISION=$REVISION" ${SMOKE_BUILD_ARGS:-} -t "$IMAGE" "$ROOT" >"$WORK/build.log" 2>&1; then
    tail -40 "$WORK/build.log" >&2
    fail "docker build failed (output above)"
fi
BUILD_S=$(elapsed "$tb")
rm -f "$CA_COPY"
grep -E '^Step [0-9]+/' "$WORK/build.log" | sed 's/^/    /'
cached=$(grep -c 'Using cache' "$WORK/build.log" || true)
# the image this tag had before, if replaced (its layers that the new one shares stay)
if [ -n "$previous" ] && [ "$previous" != "$(docker image inspect -f '{{.Id}}' "$IMAGE")" ]; then
    docker rmi "$previous" >/dev/null 2>&1 || true
fi
SIZE_MB=$(docker image inspect -f '{{.Size}}' "$IMAGE" | awk '{printf "%.0f", $1/1e6}')
ok "built in ${BUILD_S}s ($cached steps from cache), image ${SIZE_MB} MB"
# the classic builder keeps an untagged image per build stage: remove them (they are labelled).
# They are also its cache: SMOKE_KEEP_STAGES=1 keeps them, and the next build is then cached.
if [ "${SMOKE_KEEP_STAGES:-0}" = 1 ]; then
    ok "build stages kept as the cache (SMOKE_KEEP_STAGES=1): $(docker images -q --filter label=dropperlife.stage=build | wc -l) images"
else
    pruned=$(docker image prune -f --filter label=dropperlife.stage=build 2>/dev/null | awk '/Total reclaimed/ {print $4}')
    left=$(docker images -q --filter label=dropperlife.stage=build | wc -l)
    [ "$left" = 0 ] || fail "$left build-stage images left after the prune"
    ok "build stages removed (${pruned:-0B} reclaimed), none left"
fi
labels=$(docker image inspect -f '{{json .Config.Labels}}' "$IMAGE")
python3 -c 'import json, sys; l = json.loads(sys.argv[1]); need = ["title", "description", "version", "revision", "licenses"]; missing = [k for k in need if not l.get("org.opencontainers.image." + k)]; sys.exit(f"missing OCI labels: {missing}" if missing else 0)' "$labels" ||
    fail "the image lacks OCI labels"
ok "OCI labels: version $VERSION, revision $REVISION"
docker run --rm --entrypoint python "$IMAGE" -c 'import distributed' || fail "the image has no distributed (Dask)"
ok "distributed (Dask) importable in the image"

# --- 4. Run -----------------------------------------------------------------------------------
step "Start container $NAME on 127.0.0.1:$PORT (volume $VOLUME at /data)"
docker rm -f "$NAME" >/dev/null 2>&1 || true
docker volume rm -f "$VOLUME" >/dev/null 2>&1 || true
docker volume create "$VOLUME" >/dev/null
STARTED_CONTAINER=1
ts=$(date +%s.%N)
docker run -d --name "$NAME" -p "127.0.0.1:$PORT:8000" -v "$VOLUME:/data" "$IMAGE" >/dev/null ||
    fail "docker run failed (is port $PORT free? set SMOKE_PORT)"
uid=$(docker exec "$NAME" id -u)
[ "$uid" != 0 ] || fail "the container runs as root"
ok "running as $(docker exec "$NAME" id -un) (uid $uid)"

step "Wait for health (GET /health from the host, then Docker's HEALTHCHECK)"
READY_S='' HEALTHY_S=''
deadline=$(($(date +%s) + HEALTH_TIMEOUT))
while :; do
    state=$(docker inspect -f '{{.State.Status}} {{if .State.Health}}{{.State.Health.Status}}{{end}}' "$NAME")
    case $state in running*) ;; *) fail "the container stopped ($state)" ;; esac
    if [ -z "$READY_S" ]; then
        http GET /health
        [ "$CODE" = 200 ] && READY_S=$(elapsed "$ts") && ok "GET /health answered 200 after ${READY_S}s"
    fi
    case $state in
    *" healthy") HEALTHY_S=$(elapsed "$ts") && ok "docker reports healthy after ${HEALTHY_S}s" && break ;;
    *" unhealthy") fail "docker reports unhealthy: $(docker inspect -f '{{range .State.Health.Log}}{{.Output}}{{end}}' "$NAME")" ;;
    esac
    [ "$(date +%s)" -lt "$deadline" ] || fail "not healthy after ${HEALTH_TIMEOUT}s (state: $state)"
    sleep 0.5
done

# --- 5. Quick endpoints -----------------------------------------------------------------------
step "Quick endpoints"
http GET /health
expect 200 "GET /health"
[ "$(json 'j["status"]')" = ok ] || fail "GET /health: status is not ok"
ok "GET /health: $(cat "$WORK/body")"
http GET /v1/presets
expect 200 "GET /v1/presets"
ok "GET /v1/presets: $(json '", ".join(f"{len(v)} {k}" for k, v in j.items())')"
http POST /v1/fatigue '{"force_n": [80, 120, 60, 140, 80]}'
expect 200 "POST /v1/fatigue"
ok "POST /v1/fatigue: damage per passage $(json 'j["damage_per_passage"]'), $(json 'len(j["cycles"].get("ranges", []))') cycle(s)"

# --- 5b. The docs render offline in a real browser ------------------------------------------
step "Docs offline: /docs and /redoc in headless Chromium (Debian's package), screenshots not blank"
command -v chromium >/dev/null || apt_install chromium
for page in docs redoc; do
    rm -f "$WORK/$page.png"
    timeout 90 chromium --headless --no-sandbox --disable-gpu --virtual-time-budget=10000 --window-size=1280,1000 \
        --screenshot="$WORK/$page.png" "$URL/$page" >/dev/null 2>&1 || true
    [ -s "$WORK/$page.png" ] || fail "no screenshot of /$page"
    # judged inside the image (it has numpy and matplotlib): a blank page is one colour
    verdict=$(docker run --rm -i --entrypoint python "$IMAGE" -c '
import io, sys
import matplotlib.image as mpimg, numpy as np
rgb = (mpimg.imread(io.BytesIO(sys.stdin.buffer.read()), format="png")[..., :3] * 255).astype(int)
colours = len(np.unique(rgb.reshape(-1, 3), axis=0))
print(colours, round(float(rgb.std()), 1), "ok" if colours > 200 and rgb.std() > 10 else "blank")' <"$WORK/$page.png")
    case $verdict in *ok) ok "/$page rendered: $(echo "$verdict" | awk '{print $1 " colours, pixel std " $2}')" ;; *) fail "/$page looks blank ($verdict)" ;; esac
done

# --- 6. One small assessment -----------------------------------------------------------------
JOB_S=
if [ "$SKIP_ASSESSMENT" = 1 ]; then
    step "Assessment skipped (SMOKE_SKIP_ASSESSMENT=1)"
else
    step "Assessment: EN 50318 line, 3 spans, 250 km/h, droppers of span 2"
    http POST /v1/assessments '{"line": {"preset": "en50318-2002", "n_spans": 3}, "train": {"speed_kmh": 250}, "traffic": {"trains_per_day": 50}, "options": {"droppers": {"spans": [2, 2]}, "ensemble": {"members": 4}}}'
    expect 202 "POST /v1/assessments"
    id=$(json 'j["id"]')
    location=$(tr -d '\r' <"$WORK/headers" | awk 'tolower($1) == "location:" {print $2}')
    [ -n "$id" ] || fail "POST /v1/assessments: no id"
    [ "$location" = "/v1/assessments/$id" ] || fail "POST /v1/assessments: Location header is '$location'"
    ok "202, id $id, Location $location"
    tj=$(date +%s.%N)
    deadline=$(($(date +%s) + JOB_TIMEOUT))
    last=
    while :; do
        http GET "/v1/assessments/$id"
        expect 200 "GET /v1/assessments/$id"
        status=$(json 'j["status"]')
        now="$status $(json 'j.get("stage") or ""') $(json 'round(100 * (j.get("progress") or 0))')%"
        [ "$now" != "$last" ] && info "$(elapsed "$tj")s: $now" && last=$now
        case $status in
        succeeded) break ;;
        failed | cancelled) fail "the assessment $status: $(json 'j.get("error")')" ;;
        esac
        [ "$(date +%s)" -lt "$deadline" ] || fail "the assessment did not finish in ${JOB_TIMEOUT}s (last: $now)"
        sleep 2
    done
    JOB_S=$(elapsed "$tj")
    ok "succeeded after ${JOB_S}s; timings $(json 'j.get("timings_s")')"
    http GET "/v1/assessments/$id/droppers"
    expect 200 "GET /v1/assessments/$id/droppers"
    n=$(json 'len(j) if isinstance(j, list) and j and all("life_years" in r for r in j) else 0')
    [ "$n" -gt 0 ] || fail "droppers: not a non-empty list of rows with life_years: $(head -c 300 "$WORK/body")"
    ok "droppers: $n rows, shortest life $(json 'min((r["life_years"] for r in j if r["life_years"] is not None), default=None)') years"
    http GET "/v1/assessments/$id/plots/life.png"
    expect 200 "GET /v1/assessments/$id/plots/life.png"
    [ "$(head -c 8 "$WORK/body" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] || fail "life.png is not a PNG"
    ok "life.png: PNG, $(wc -c <"$WORK/body") bytes"
fi

# --- 6b. Readiness and metrics ----------------------------------------------------------------
step "Readiness and metrics"
http GET /ready
expect 200 "GET /ready"
ok "GET /ready: $(cat "$WORK/body")"
http GET /metrics
expect 200 "GET /metrics"
grep -q '^dropperlife_jobs{kind="assessment",status=' "$WORK/body" || fail "/metrics has no dropperlife_jobs"
ok "GET /metrics: $(grep -c '^dropperlife_' "$WORK/body") dropperlife samples"

# --- 6c. Arbitrary UID (OpenShift-style --user 12345:0) -----------------------------------------
step "Arbitrary UID: --user 12345:0 on a fresh volume"
docker volume rm -f "$VOLUME-uid" >/dev/null 2>&1 || true
docker run -d --name "$NAME-uid" --user 12345:0 -p "127.0.0.1:$((PORT + 1)):8000" -v "$VOLUME-uid:/data" "$IMAGE" >/dev/null ||
    fail "docker run --user 12345:0 failed"
UID_URL=http://127.0.0.1:$((PORT + 1))
uid_ok=
for _ in $(seq 120); do
    if curl -fsS "$UID_URL/health" >/dev/null 2>&1; then uid_ok=1 && break; fi
    sleep 0.5
done
[ -n "$uid_ok" ] || { docker logs --tail 20 "$NAME-uid" >&2; docker rm -f "$NAME-uid" >/dev/null; fail "not up as uid 12345"; }
code=$(curl -s -o "$WORK/uid.json" -w '%{http_code}' -H 'content-type: application/json' \
    -d '{"train": {"speed_kmh": 250}, "traffic": {"trains_per_day": 1}, "line": {"n_spans": 3}}' "$UID_URL/v1/assessments")
docker exec "$NAME-uid" sh -c 'ls -ln /data | head -3' | sed 's/^/    /'
docker rm -f "$NAME-uid" >/dev/null
docker volume rm -f "$VOLUME-uid" >/dev/null
[ "$code" = 202 ] || fail "as uid 12345 a submission answered $code: $(cat "$WORK/uid.json")"
ok "uid 12345 (group 0) ran the service and stored a job on its volume (202)"

# --- 7. Stop ----------------------------------------------------------------------------------
if [ "$KEEP" = 1 ]; then
    step "Leaving $NAME running on $URL (SMOKE_KEEP=1); remove with: docker rm -f $NAME; docker volume rm $VOLUME"
else
    step "Stop and remove"
    tst=$(date +%s.%N)
    docker stop -t 30 "$NAME" >/dev/null
    STOP_S=$(elapsed "$tst")
    code=$(docker inspect -f '{{.State.ExitCode}}' "$NAME")
    docker rm "$NAME" >/dev/null
    docker volume rm "$VOLUME" >/dev/null
    STARTED_CONTAINER=0
    ok "stopped in ${STOP_S}s (exit code $code), container and volume removed"
fi

step "Figures"
info "base image           $BASE_IMAGE"
info "image size           ${SIZE_MB} MB"
info "build                ${BUILD_S}s ($cached steps from cache)"
info "start to GET /health ${READY_S}s"
info "start to healthy     ${HEALTHY_S}s"
if [ -n "$JOB_S" ]; then info "assessment           ${JOB_S}s"; fi
info "total                $(elapsed "$T0")s"
