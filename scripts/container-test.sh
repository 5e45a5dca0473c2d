#!/usr/bin/env bash
# Build the SITL and companion images with Podman and fly the tower mission across a user-defined network: the
# SITL in one container, the companion in another, a Zenoh router in a third; scored on the host as the demo
# scores it (python -m harness.score_flight). Needs root (rootful Podman), podman, runc and mmdebstrap:
#   apt-get install mmdebstrap podman runc netavark aardvark-dns iptables
#   bash scripts/container-test.sh            # exit 0: built, flown, within the demo's bounds
# The base image is a Debian 12 minbase rootfs made with mmdebstrap from this machine's apt mirror and cached in
# $UAV_CONTAINER_CACHE (default ~/.cache/uav-containers) between runs. pip inside a build sees this machine's CA
# bundle and pip configuration (and any local wheel folder it names), mounted read-only. Podman's settings come
# from docker/podman/containers.conf (runc, cgroupfs, ulimits); netavark's changes to the firewall and to
# net.ipv4.ip_forward are put back at the end.
set -euo pipefail
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$top"
export CONTAINERS_CONF="$top/docker/podman/containers.conf"
cache="${UAV_CONTAINER_CACHE:-$HOME/.cache/uav-containers}"
tag="${UAV_IMAGE_TAG:-test}"
run_id="uavct$$"
PY="$top/.venv/bin/python"
say() { echo "container-test: $*" >&2; }

for tool in podman mmdebstrap runc iptables-save; do
  command -v "$tool" >/dev/null || { say "$tool not found: apt-get install mmdebstrap podman runc netavark aardvark-dns iptables"; exit 2; }
done
[ "$(id -u)" = 0 ] || { say "needs root (rootful Podman)"; exit 2; }
[ -x "$PY" ] || { say "no .venv: run bash scripts/bootstrap.sh first (the host scores the flight)"; exit 2; }

# netavark (builds and runs alike) changes the firewall and net.ipv4.ip_forward: saved now, put back at the end
fw="$(mktemp)"
iptables-save > "$fw"
fwd="$(sysctl -n net.ipv4.ip_forward)"
started=()
cleanup() {
  set +e
  for c in "${started[@]}"; do podman logs "$c" > "${UAV_CONTAINER_LOGS:-/tmp}/$c.log" 2>&1; done
  [ ${#started[@]} -gt 0 ] && podman rm --force --time 5 "${started[@]}" >/dev/null 2>&1
  podman network rm --force "$run_id" >/dev/null 2>&1
  iptables-restore < "$fw"
  sysctl -qw net.ipv4.ip_forward="$fwd"
  rm -f "$fw"
  [ ${#started[@]} -gt 0 ] && say "logs in ${UAV_CONTAINER_LOGS:-/tmp}/$run_id-{router,sitl,companion}.log"
}
trap cleanup EXIT

# 1. the base image: a Debian 12 minbase rootfs, cached
mirror="${UAV_DEBIAN_MIRROR:-$(sed -n 's/^URIs: *\(http[^ ]*debian\)$/\1/p' /etc/apt/sources.list.d/debian.sources 2>/dev/null | head -1)}"
mirror="${mirror:-http://deb.debian.org/debian}"
mkdir -p "$cache"
# a folder of that name is what the script wrote before it told mmdebstrap the format: made again as a tar
if [ -d "$cache/rootfs-bookworm.tar" ]; then rm -rf "$cache/rootfs-bookworm.tar"; fi
if [ ! -s "$cache/rootfs-bookworm.tar" ]; then
  say "making the base rootfs from $mirror"
  # --format: mmdebstrap takes the format from the name, and ".part" is none it knows (it would write a folder)
  mmdebstrap --quiet --variant=minbase --format=tar bookworm "$cache/rootfs-bookworm.tar.part" "$mirror"
  mv "$cache/rootfs-bookworm.tar.part" "$cache/rootfs-bookworm.tar"
fi
if ! podman image exists localhost/uav-base:bookworm; then
  podman import --quiet "$cache/rootfs-bookworm.tar" localhost/uav-base:bookworm >/dev/null
fi

# 2. the two images; pip's configuration and local indexes of this machine mounted read-only
# pip's settings of this machine as build arguments (the CA bundle mounted apart: apt in the build writes
# /etc/ssl/certs), and every local folder they name mounted at its own path
mounts=()
build_args=(--build-arg BASE_IMAGE=localhost/uav-base:bookworm --build-arg TORCH_INDEX_URL=)
while IFS='=' read -r k v; do
  case "$k" in
    mount) mounts+=(--volume "$v:$v:ro") ;;
    cert) mounts+=(--volume "$v:/run/host-ca.crt:ro"); build_args+=(--build-arg PIP_CERT=/run/host-ca.crt) ;;
    *) build_args+=(--build-arg "$k=$v") ;;
  esac
done < <("$PY" - <<'PYEOF'
import os, re, subprocess, sys
out = subprocess.run([sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True).stdout
conf = {}
for line in out.splitlines():
    k, _, v = line.partition("=")
    conf[k.split(".", 1)[-1]] = v.strip().strip("'")
cert = os.environ.get("PIP_CERT") or conf.get("cert")
if cert and os.path.isfile(cert):
    print(f"cert={cert}")
links = " ".join(x for x in (os.environ.get("PIP_FIND_LINKS"), conf.get("find-links")) if x)
index = " ".join(x for x in (os.environ.get("PIP_EXTRA_INDEX_URL"), conf.get("extra-index-url")) if x)
if links:
    print(f"PIP_FIND_LINKS={links}")
if index:
    print(f"PIP_EXTRA_INDEX_URL={index}")
seen = set()
for tok in re.findall(r"(?:file://)?(/[^\s']+)", links + " " + index):
    d = tok[:-len("/simple")] if tok.endswith("/simple") else tok
    if os.path.isdir(d) and d not in seen:
        seen.add(d)
        print(f"mount={d}")
PYEOF
)
for target in sitl companion; do
  t0=$SECONDS
  set +e
  podman build --quiet --format docker --target "$target" "${build_args[@]}" "${mounts[@]}" \
    -f docker/Dockerfile -t "localhost/uav-$target:$tag" . 2>&1 >/dev/null \
    | grep -v -e "is ignored: it is neither a file nor a directory" -e "^debconf: delaying" >&2
  st=${PIPESTATUS[0]}
  set -e
  [ "$st" = 0 ] || { say "building $target failed (podman build exit $st)"; exit 1; }
  podman tag "localhost/uav-$target:$tag" "localhost/uav-$target:latest"  # what docker/compose.yaml names
  say "built localhost/uav-$target:$tag in $((SECONDS - t0)) s"
done

# 3. the flight: router, SITL and companion on a user-defined network, every process a Zenoh client of the router
zport="$("$PY" -c 'from harness.ports import free_tcp_port; print(free_tcp_port())')"
podman network create "$run_id" >/dev/null
common=(--detach --network "$run_id" -e UAV_ZENOH_CONNECT="tcp/$run_id-router:7447" -e UAV_ZENOH_MODE=client)
podman run --detach --network "$run_id" --name "$run_id-router" -p "127.0.0.1:$zport:7447" \
  "localhost/uav-companion:$tag" router >/dev/null
started+=("$run_id-router")
podman run "${common[@]}" --name "$run_id-sitl" -e UAV_MAVLINK_OUT="udp:$run_id-companion:14540" \
  -e UAV_WORLD="${UAV_WORLD:-paper}" -e UAV_AUTOPILOT="${UAV_AUTOPILOT:-px4}" "localhost/uav-sitl:$tag" >/dev/null
started+=("$run_id-sitl")
podman run "${common[@]}" --name "$run_id-companion" -e UAV_TAKEOFF=5 "localhost/uav-companion:$tag" >/dev/null
started+=("$run_id-companion")
say "flying: router $run_id-router (host port $zport), SITL $run_id-sitl, companion $run_id-companion"
"$PY" -m harness.score_flight --zenoh-connect "tcp/127.0.0.1:$zport" --world "${UAV_WORLD:-paper}" \
  --autopilot "${UAV_AUTOPILOT:-px4}" --timeout "${UAV_FLIGHT_TIMEOUT_S:-600}" &
scorer=$!
# the health checks, once the companion flies (Podman runs HEALTHCHECKs from systemd timers; none here, so by hand)
health_rc=0
t_end=$((SECONDS + 120))
until [ "$(podman inspect --format '{{.State.Status}}' "$run_id-companion" 2>/dev/null)" != running ] \
      || [ "$SECONDS" -ge "$t_end" ]; do
  if podman healthcheck run "$run_id-companion" >/dev/null 2>&1; then break; fi
  sleep 5
done
for c in router sitl companion; do
  if podman healthcheck run "$run_id-$c" >/dev/null 2>&1; then say "$c: healthy"
  else say "$c: UNHEALTHY ($(podman inspect --format '{{.State.Status}}' "$run_id-$c" 2>/dev/null))"; health_rc=1; fi
done
# the scorer ends with the report; a companion that exits without one ends it after 15 s
while kill -0 "$scorer" 2>/dev/null; do
  if [ "$(podman inspect --format '{{.State.Status}}' "$run_id-companion" 2>/dev/null)" != running ]; then
    sleep 15
    kill "$scorer" 2>/dev/null && say "the companion exited without a report"
    break
  fi
  sleep 2
done
set +e
wait "$scorer"
rc=$?
set -e
[ "$rc" = 0 ] && [ "$health_rc" != 0 ] && rc=1
say "$([ "$rc" = 0 ] && echo PASSED || echo FAILED) (scorer and health checks)"
exit "$rc"
