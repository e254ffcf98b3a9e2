#!/usr/bin/env bash
# Checks the load balancer of docker/compose.yaml's `scale` profile without Docker: three
# release replicas on loopback, started with the environment compose.yaml gives them, share
# one PostgreSQL (a throwaway server in a temporary directory), behind a real nginx running
# a copy of docker/nginx.conf in which only the replicas' host names, the listening port and
# nginx's temporary paths are replaced. It checks that:
#   - `nginx -t` accepts the configuration;
#   - requests through nginx reach every replica (each replica's /metrics counts them);
#   - requests with one Idempotency-Key all reach one replica and get one job;
#   - a 120 MB upload passes (client_max_body_size, request buffering);
#   - a `Prefer: wait` request longer than nginx's default 60 s read timeout is answered;
#   - a 202's Location works through nginx, and job URLs answer from every replica.
# Not part of `cargo test` (it needs nginx and takes about two minutes); see
# docs/deployment.md. Usage:
#   docker/check_nginx.sh [BINARY]     (default: target/release/beltrami)
# NGINX_CONF=FILE checks another configuration (default: docker/nginx.conf); KEEP=1 keeps
# the temporary directory (logs); LONG_JOB_MS sets the jobs' delay (default 65000).
# Needs nginx (apt-get install -y nginx), PostgreSQL's server (apt-get install -y
# postgresql), curl and jq. As root, PostgreSQL runs as the `postgres` user (runuser).
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
nginx_conf=$(realpath "${NGINX_CONF:-$root/docker/nginx.conf}")
binary=$(realpath "${1:-$root/target/release/beltrami}")
# Every job sleeps this long before it computes, so that one `Prefer: wait` outlasts nginx's
# default proxy_read_timeout (60 s).
long_job_ms=${LONG_JOB_MS:-65000}

for tool in nginx curl jq; do
    command -v "$tool" >/dev/null || { echo "check_nginx: $tool is missing" >&2; exit 2; }
done
pg_bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)
[ -x "$pg_bin/initdb" ] || { echo "check_nginx: no PostgreSQL server (initdb)" >&2; exit 2; }
[ -x "$binary" ] || { echo "check_nginx: no binary $binary (cargo build --release)" >&2; exit 2; }

work=$(mktemp -d /tmp/beltrami-check-nginx.XXXXXX)
chmod 755 "$work"
pids=()
as_postgres() {
    if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}
cleanup() {
    for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
    [ -f "$work/nginx.pid" ] && kill "$(cat "$work/nginx.pid")" 2>/dev/null || true
    [ -d "$work/pg" ] && as_postgres "$pg_bin/pg_ctl" -D "$work/pg" -m immediate stop >/dev/null 2>&1 || true
    if [ -n "${KEEP:-}" ]; then echo "kept $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT

failures=0
pass() { echo "ok   $*"; }
fail() { echo "FAIL $*"; failures=$((failures + 1)); }
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

# PostgreSQL.
mkdir -p "$work/pg"
[ "$(id -u)" = 0 ] && chown postgres:postgres "$work/pg"
as_postgres "$pg_bin/initdb" -D "$work/pg" -U postgres -A trust -E UTF8 --no-sync >/dev/null
pg_port=$(free_port)
as_postgres "$pg_bin/pg_ctl" -D "$work/pg" -l "$work/pg/server.log" -w -t 60 \
    -o "-p $pg_port -k $work/pg -c listen_addresses=127.0.0.1 -c fsync=off" start >/dev/null
database_url="postgres://postgres@127.0.0.1:$pg_port/postgres"
psql_count() {
    as_postgres "$pg_bin/psql" -h 127.0.0.1 -p "$pg_port" -U postgres -Atc "$1"
}

# The replicas, with compose.yaml's replica environment (the x-replica-environment block).
replica_env=()
while IFS= read -r line; do
    replica_env+=("$line")
done < <(awk '/^x-replica-environment:/ {on = 1; next} on && /^[^ ]/ {on = 0} on && /BELTRAMI_/ {
    sub(/^ +/, ""); sub(/: /, "="); gsub(/"/, ""); print }' "$root/docker/compose.yaml")
[ "${#replica_env[@]}" -gt 0 ] || { echo "check_nginx: no replica environment in compose.yaml" >&2; exit 2; }
replica_ports=()
for i in 1 2 3; do
    port=$(free_port)
    replica_ports+=("$port")
    env "${replica_env[@]}" BELTRAMI_BIND="127.0.0.1:$port" BELTRAMI_DATABASE_URL="$database_url" \
        BELTRAMI_REPLICA_NAME="replica-$i" BELTRAMI_DEBUG_JOB_DELAY_MS="$long_job_ms" \
        BELTRAMI_LOG_JSON=true "$binary" serve >"$work/replica-$i.log" 2>&1 &
    pids+=("$!")
done
for port in "${replica_ports[@]}"; do
    for _ in $(seq 100); do
        curl -fsS "http://127.0.0.1:$port/readyz" >/dev/null 2>&1 && break
        sleep 0.2
    done
    curl -fsS "http://127.0.0.1:$port/readyz" >/dev/null || { echo "replica on $port did not start" >&2; exit 1; }
done
echo "replica environment: ${replica_env[*]}"

# nginx, on a copy of the committed configuration.
nginx_port=$(free_port)
mkdir -p "$work/nginx/logs"
sed -e "s/replica-1:8080/127.0.0.1:${replica_ports[0]}/" \
    -e "s/replica-2:8080/127.0.0.1:${replica_ports[1]}/" \
    -e "s/replica-3:8080/127.0.0.1:${replica_ports[2]}/" \
    -e "s/listen 8090;/listen 127.0.0.1:$nginx_port;/" \
    -e "s|^http {|http {\n    client_body_temp_path $work/nginx/body;\n    proxy_temp_path $work/nginx/proxy;\n    access_log $work/nginx/logs/access.log;|" \
    "$nginx_conf" >"$work/nginx.conf"
if grep -q "replica-[123]:" "$work/nginx.conf"; then fail "the upstream names were not all replaced"; fi
globals="pid $work/nginx.pid; error_log $work/nginx/logs/error.log;"
[ "$(id -u)" = 0 ] && globals="$globals user root;"
if nginx -t -q -p "$work/nginx" -c "$work/nginx.conf" -g "$globals"; then
    pass "nginx -t accepts $(basename "$nginx_conf") (nginx $(nginx -v 2>&1 | sed 's|.*/||'))"
else
    fail "nginx -t"; exit 1
fi
nginx -p "$work/nginx" -c "$work/nginx.conf" -g "$globals"
lb="http://127.0.0.1:$nginx_port"
for _ in $(seq 50); do curl -fsS "$lb/healthz" >/dev/null 2>&1 && break; sleep 0.1; done

# `route` requests counted by each replica (beltrami_http_requests_total, any method and status).
counts() {
    for port in "${replica_ports[@]}"; do
        curl -fsS "http://127.0.0.1:$port/metrics" |
            awk -v route="route=\"$1\"" 'index($0, "beltrami_http_requests_total{") == 1 && index($0, route) {
                n += $NF } END { printf "%d ", n }'
    done
}
octahedron='v 1 0 0
v -1 0 0
v 0 1 0
v 0 -1 0
v 0 0 1
v 0 0 -1
f 1 3 5
f 3 2 5
f 2 4 5
f 4 1 5
f 3 1 6
f 2 3 6
f 4 2 6
f 1 4 6'
printf '%s\n' "$octahedron" >"$work/octa.obj"

# The long wait first (it ends after the job's delay, while the other checks run).
curl -sS -o "$work/long.body" -w '%{http_code} %{time_total}' -H 'content-type: model/obj' \
    -H 'prefer: wait=150' --data-binary @"$work/octa.obj" "$lb/v1/curvature" >"$work/long.status" &
long_pid=$!

# Spread: requests without a key reach every replica.
before=($(counts /healthz))
for _ in $(seq 60); do curl -fsS -o /dev/null "$lb/healthz"; done
after=($(counts /healthz))
spread=$(for i in 0 1 2; do printf '%d ' $((after[i] - before[i])); done)
if [ "$((after[0] - before[0]))" -gt 0 ] && [ "$((after[1] - before[1]))" -gt 0 ] &&
    [ "$((after[2] - before[2]))" -gt 0 ]; then
    pass "60 requests without a key spread over the three replicas: $spread"
else
    fail "60 requests without a key reached: $spread"
fi

# One Idempotency-Key: every request on one replica, one job.
before=($(counts /v1/curvature))
locations=()
statuses=()
for i in $(seq 6); do
    answer=$(curl -sS -D - -o "$work/keyed-$i.body" -H 'content-type: model/obj' \
        -H 'prefer: respond-async' -H 'idempotency-key: check-nginx-1' \
        --data-binary @"$work/octa.obj" "$lb/v1/curvature" | tr -d '\r')
    statuses+=("$(printf '%s' "$answer" | awk 'NR == 1 { print $2 }')")
    locations+=("$(printf '%s' "$answer" | awk 'tolower($1) == "location:" { print $2 }')")
done
after=($(counts /v1/curvature))
reached=$(for i in 0 1 2; do printf '%d ' $((after[i] - before[i])); done)
distinct=$(printf '%s\n' "${locations[@]}" | sort -u | wc -l)
if [ "$distinct" = 1 ] && [ -n "${locations[0]}" ] && echo "$reached" | grep -Eq '^(6 0 0|0 6 0|0 0 6) $'; then
    pass "6 requests with one Idempotency-Key reached one replica ($reached) and got one job ${locations[0]}"
else
    fail "one Idempotency-Key: replicas reached $reached, answers ${statuses[*]}, Locations ${locations[*]}"
    for i in $(seq 6); do echo "     answer $i: ${statuses[i - 1]} $(head -c 300 "$work/keyed-$i.body")"; done
fi
location=${locations[0]}
reused=$(curl -sS -o /dev/null -w '%{http_code}' -H 'content-type: model/obj' \
    -H 'prefer: respond-async' -H 'idempotency-key: check-nginx-1' \
    --data-binary $'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' "$lb/v1/curvature")
[ "$reused" = 422 ] && pass "the key with another body: 422" || fail "the key with another body: $reused"

# The 202's Location through nginx, and on every replica.
status=$(curl -sS -o "$work/job.json" -w '%{http_code}' "$lb$location")
if [ "$status" = 200 ] && [ "$(jq -r .id "$work/job.json")" = "${location##*/}" ]; then
    pass "the 202's Location answers through nginx ($(jq -r .status "$work/job.json"))"
else
    fail "GET $location through nginx: $status"
fi
for port in "${replica_ports[@]}"; do
    status=$(curl -sS -o "$work/job-$port.json" -w '%{http_code}' "http://127.0.0.1:$port$location")
    if [ "$status" != 200 ] || [ "$(jq -r .id "$work/job-$port.json")" != "${location##*/}" ]; then
        fail "GET $location on the replica on port $port: $status"
    fi
done
pass "GET $location answered by each replica directly"

# A 120 MB upload (a mesh padded with comment lines) through nginx.
{
    printf '%s\n' "$octahedron"
    head -c 120000000 /dev/zero | tr '\0' 'x' | fold -w 999 | sed 's/^/# /'
} >"$work/large.obj"
size=$(stat -c %s "$work/large.obj")
answer=$(curl -sS -o "$work/large.body" -w '%{http_code} %{time_total}' -H 'content-type: model/obj' \
    -H 'prefer: respond-async' --data-binary @"$work/large.obj" "$lb/v1/curvature")
if [ "${answer%% *}" = 202 ]; then
    pass "a $((size / 1000000)) MB upload through nginx: 202 in ${answer#* } s"
else
    fail "a $((size / 1000000)) MB upload through nginx: $answer $(head -c 300 "$work/large.body")"
fi

# The long wait's answer, then the keyed job's result from nginx and every replica.
wait "$long_pid" || true
long=$(cat "$work/long.status")
if [ "${long%% *}" = 200 ] && jq -e .summary "$work/long.body" >/dev/null 2>&1; then
    pass "a Prefer: wait request of $(printf '%.0f' "${long#* }") s through nginx: 200 with the result"
else
    fail "a long Prefer: wait through nginx: $long $(head -c 300 "$work/long.body")"
fi
for _ in $(seq 300); do
    [ "$(curl -fsS "$lb$location" | jq -r .status)" = succeeded ] && break
    sleep 0.5
done
curl -fsS -o "$work/result-lb" "$lb$location/result" || fail "GET $location/result through nginx"
for port in "${replica_ports[@]}"; do
    curl -fsS -o "$work/result-$port" "http://127.0.0.1:$port$location/result" &&
        cmp -s "$work/result-lb" "$work/result-$port" ||
        fail "$location/result on the replica on port $port differs or fails"
done
pass "$location/result is the same through nginx and from each replica"
rows=$(psql_count "SELECT count(*) FROM jobs WHERE idempotency_key = 'check-nginx-1'" || echo '?')
echo "jobs recorded with the key: $rows"

if [ "$failures" -gt 0 ]; then
    echo "$failures check(s) failed (logs: KEEP=1 $0 keeps $work)"
    exit 1
fi
echo "all checks passed"
