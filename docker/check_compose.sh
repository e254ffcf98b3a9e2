#!/usr/bin/env bash
# Checks docker/compose.yaml's `scale` profile itself: builds the image, starts PostgreSQL,
# the three replicas and nginx with `docker compose --profile scale up`, and checks through
# nginx (port 8090) and on each replica's container address that:
#   - every container becomes healthy (PostgreSQL's and the replicas' health checks) and
#     nginx answers /readyz;
#   - 30 jobs submitted through nginx with `Prefer: respond-async` all succeed, with one
#     replica `docker kill -s KILL`ed while it runs some of them: the others finish its jobs
#     within the lease (BELTRAMI_LEASE_S, 30 s) plus 20 s (their poll, and the job run again
#     on a machine busy with the other jobs);
#   - the killed replica, started again, and the others answer every job's URL with the same
#     result bytes, and the database holds exactly one succeeded row per job;
#   - a cancellation sent to one replica stops a job running on another.
# Not part of `cargo test` (it needs a Docker engine with the images compose.yaml names, and
# takes several minutes, most of it the image's build); see docs/deployment.md. Usage:
#   docker/check_compose.sh
# COMPOSE='docker-compose' names another compose command (default: `docker compose`);
# KEEP=1 leaves the containers running (`docker compose -p beltrami-check down -v` removes
# them). Needs curl, jq and bc.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
read -r -a compose <<<"${COMPOSE:-docker compose}"
project=beltrami-check
dc() { "${compose[@]}" -p "$project" -f "$root/docker/compose.yaml" --profile scale "$@"; }
for tool in curl jq bc docker; do
    command -v "$tool" >/dev/null || { echo "check_compose: $tool is missing" >&2; exit 2; }
done
work=$(mktemp -d /tmp/beltrami-check-compose.XXXXXX)
cleanup() {
    if [ -n "${KEEP:-}" ]; then
        echo "kept the containers and $work"
    else
        dc down -v --remove-orphans >/dev/null 2>&1 || true
        rm -rf "$work"
    fi
}
trap cleanup EXIT

failures=0
pass() { echo "ok   $*"; }
fail() { echo "FAIL $*"; failures=$((failures + 1)); }
lb=http://127.0.0.1:8090

dc config -q && pass "compose.yaml parses ($("${compose[@]}" version --short 2>/dev/null || true))"
started=$(date +%s)
dc build >"$work/build.log" 2>&1 || { tail -30 "$work/build.log"; fail "build"; exit 1; }
pass "the image builds ($(($(date +%s) - started)) s)"
dc up -d >"$work/up.log" 2>&1 || { cat "$work/up.log"; fail "up"; exit 1; }

container() { dc ps -q "$1"; }
health() { docker inspect -f '{{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}}' "$(container "$1")"; }
address() { docker inspect -f '{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}' "$(container "$1")"; }
wait_healthy() {
    for _ in $(seq 120); do
        [ "$(health "$1")" = healthy ] && return 0
        sleep 1
    done
    return 1
}
for service in postgres replica-1 replica-2 replica-3; do
    if wait_healthy "$service"; then pass "$service healthy"; else fail "$service: $(health "$service")"; dc logs --tail 30 "$service"; exit 1; fi
done
for _ in $(seq 60); do curl -fsS "$lb/readyz" >/dev/null 2>&1 && break; sleep 1; done
curl -fsS "$lb/readyz" >/dev/null && pass "nginx answers /readyz on 8090" || { fail "nginx /readyz"; exit 1; }
declare -A replica_url
for i in 1 2 3; do replica_url[replica-$i]="http://$(address replica-$i):8080"; done

# A mesh whose smoothing takes about a second (16k vertices), made by the image's own binary.
docker run --rm --entrypoint /usr/local/bin/beltrami "$(docker inspect -f '{{.Image}}' "$(container replica-1)")" \
    generate sphere --levels 6 -o /dev/stdout >"$work/sphere.obj"
[ -s "$work/sphere.obj" ] || { fail "generating the mesh"; exit 1; }
submit() {
    curl -sS -D - -o /dev/null -H 'content-type: model/obj' -H 'prefer: respond-async' \
        --data-binary @"$work/sphere.obj" "$lb/v1/smooth?method=implicit&steps=$1" |
        tr -d '\r' | awk 'tolower($1) == "location:" { print $2 }'
}
job() { curl -fsS "${job_base:-$lb}$1"; }

# 30 jobs, then kill -9 a replica running some of them.
locations=()
for _ in $(seq 30); do locations+=("$(submit 8)"); done
[ "$(printf '%s\n' "${locations[@]}" | grep -c '^/v1/jobs/')" = 30 ] && pass "30 jobs accepted through nginx" ||
    { fail "30 submissions: ${locations[*]}"; exit 1; }
victim=""
for _ in $(seq 100); do
    for location in "${locations[@]}"; do
        j=$(job "$location")
        if [ "$(jq -r .status <<<"$j")" = running ]; then victim=$(jq -r .replica <<<"$j"); break 2; fi
    done
    sleep 0.1
done
[ -n "$victim" ] || { fail "no job was seen running"; exit 1; }
docker kill -s KILL "$(container "$victim")" >/dev/null
killed_ns=$(date +%s%N)
killed=$((killed_ns / 1000000000))
pass "docker kill -s KILL $victim, seen running a job"
# From here on, ask a survivor directly: through nginx, a request hashed to the dead replica
# waits for its connection to fail first (about 3 s here), which would time the polling.
survivor=replica-1
[ "$victim" = replica-1 ] && survivor=replica-2
job_base=${replica_url[$survivor]}
# Seconds after the kill until every job succeeded (at most 300; a failed job ends the wait).
all_succeed() {
    local pending status
    while [ "$(($(date +%s) - killed))" -le 300 ]; do
        pending=0
        for location in "${locations[@]}"; do
            status=$(job "$location" 2>/dev/null | jq -r .status) || status=unreachable
            [ "$status" = failed ] && { echo "$location failed"; return 1; }
            [ "$status" = succeeded ] || pending=$((pending + 1))
        done
        [ "$pending" = 0 ] && { echo "$(($(date +%s) - killed))"; return 0; }
        sleep 0.5
    done
    return 1
}
if taken=$(all_succeed); then
    pass "all 30 jobs succeeded, the last ${taken} s after the kill"
else
    fail "some of the 30 jobs did not succeed within 300 s of the kill: $taken"
fi
# Taken over: the jobs the kill interrupted are those in a later attempt; each ran again on
# a survivor, its attempt started once the lease expired: within the lease (renewed every
# third of it) plus the survivors' 1 s poll and a few seconds, by the attempt's own
# `started_at`.
taken_over=0
for location in "${locations[@]}"; do
    j=$(job "$location")
    attempt=$(jq -r .attempt <<<"$j")
    [ "$attempt" -ge 2 ] || continue
    taken_over=$((taken_over + 1))
    runner=$(jq -r .replica <<<"$j")
    started=$(echo "scale=2; ($(date -d "$(jq -r .started_at <<<"$j")" +%s%N) - $killed_ns) / 1000000000" | bc)
    if [ "$runner" != "$victim" ] && [ "$(echo "$started <= 30 + 5" | bc)" = 1 ]; then
        pass "${location##*/}: attempt $attempt on $runner started ${started} s after the kill (lease 30 s)"
    else
        fail "${location##*/}: attempt $attempt on $runner started ${started} s after the kill (lease 30 s)"
    fi
done
[ "$taken_over" -gt 0 ] || fail "the kill interrupted no job (longer jobs would)"
replicas_used=$(for location in "${locations[@]}"; do job "$location" | jq -r .replica; done | sort | uniq -c | tr -s ' ' | tr '\n' ';')
attempts=$(for location in "${locations[@]}"; do job "$location" | jq -r .attempt; done | sort | uniq -c | tr -s ' ' | tr '\n' ';')
pass "jobs by replica:$replicas_used attempts:$attempts"

# The killed replica started again (`docker kill` is a manual stop for the restart policy),
# then every replica answers every job and serves the same result.
dc start "$victim" >/dev/null 2>&1
wait_healthy "$victim" && pass "$victim started again, healthy" || fail "$victim did not start again"
replica_url[$victim]="http://$(address "$victim"):8080"
mismatches=0
for location in "${locations[@]}"; do
    sums=""
    for replica in replica-1 replica-2 replica-3; do
        sum=$(curl -fsS "${replica_url[$replica]}$location/result" | sha256sum | cut -c1-16) || sum=unreachable
        sums="$sums $sum"
    done
    [ "$(tr ' ' '\n' <<<"$sums" | grep -v '^$' | sort -u | wc -l)" = 1 ] || { mismatches=$((mismatches + 1)); echo "     $location:$sums"; }
done
[ "$mismatches" = 0 ] && pass "every replica serves every job's result, the same bytes" || fail "$mismatches jobs' results differ or are missing on some replica"
psql() { dc exec -T postgres psql -U beltrami -d beltrami -Atc "$1"; }
ids=$(printf "'%s'," "${locations[@]##*/}")
rows=$(psql "SELECT count(*), count(DISTINCT id), count(*) FILTER (WHERE state = 'succeeded') FROM jobs WHERE id IN (${ids%,})")
[ "$rows" = "30|30|30" ] && pass "the database: one succeeded row per job ($rows)" || fail "the database's rows: $rows (count, distinct, succeeded)"

# A cancellation sent to one replica stops a job running on another.
location=$(submit 1000)
runner=""
for _ in $(seq 100); do
    j=$(job "$location")
    [ "$(jq -r .status <<<"$j")" = running ] && { runner=$(jq -r .replica <<<"$j"); break; }
    sleep 0.1
done
other=replica-1
[ "$runner" = replica-1 ] && other=replica-2
status=$(curl -sS -o /dev/null -w '%{http_code}' -X DELETE "${replica_url[$other]}$location")
for _ in $(seq 100); do
    [ "$(job "$location" | jq -r .status)" = cancelled ] && break
    sleep 0.1
done
final=$(job "$location" | jq -r .status)
[ -n "$runner" ] && [ "$final" = cancelled ] && pass "DELETE on $other ($status) cancelled the job running on $runner" ||
    fail "cancellation across replicas: runner '$runner', DELETE $status on $other, final status $final"

if [ "$failures" = 0 ]; then echo "check_compose: all checks passed"; else echo "check_compose: $failures failed"; exit 1; fi
