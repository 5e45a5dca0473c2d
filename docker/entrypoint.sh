#!/usr/bin/env bash
# The containers' entrypoint: sitl | companion | router | health | any other command, configured by environment
# variables (docker/README.md lists them). A missing or malformed variable stops the container with a message that
# names it (exit 2); the HEALTHCHECK then fails too.
set -euo pipefail

die() { echo "entrypoint: $*" >&2; exit 2; }

# append to the array named $1: "a,b c" -> FLAG a FLAG b FLAG c
add_flags() {
  local -n arr="$1"
  local flag="$2" x
  for x in ${3//,/ }; do arr+=("$flag" "$x"); done
}

# append the Zenoh arguments to the array named $1
add_zenoh_args() {
  add_flags "$1" --zenoh-connect "${UAV_ZENOH_CONNECT:-}"
  add_flags "$1" --zenoh-listen "${UAV_ZENOH_LISTEN:-}"
  local -n arr2="$1"
  case "${UAV_ZENOH_MODE:=peer}" in peer|client) ;; *) die "UAV_ZENOH_MODE=$UAV_ZENOH_MODE: expected peer or client" ;; esac
  arr2+=(--zenoh-mode "$UAV_ZENOH_MODE")
  # scouting: on by default only when no endpoint is given (containers on one network find each other)
  case "${UAV_ZENOH_SCOUTING:-auto}" in
    on) ;;
    off) arr2+=(--no-zenoh-scouting) ;;
    auto) if [ -n "${UAV_ZENOH_CONNECT:-}${UAV_ZENOH_LISTEN:-}" ]; then arr2+=(--no-zenoh-scouting); fi ;;
    *) die "UAV_ZENOH_SCOUTING=${UAV_ZENOH_SCOUTING}: expected on, off or auto" ;;
  esac
}

# wait until HOST resolves (a peer container not created yet), at most UAV_RESOLVE_TIMEOUT_S
wait_for_host() {
  local host="$1" t_end=$((SECONDS + ${UAV_RESOLVE_TIMEOUT_S:-60}))
  until getent hosts "$host" >/dev/null 2>&1; do
    [ "$SECONDS" -ge "$t_end" ] && die "cannot resolve $host after ${UAV_RESOLVE_TIMEOUT_S:-60} s ($2)"
    sleep 0.5
  done
}

is_number() { [[ "$1" =~ ^[0-9]+([.][0-9]+)?$ ]]; }

role_file="${UAV_ROLE_FILE:-/tmp/uav-role}"  # the main process writes its role here for the HEALTHCHECK
id="${UAV_VEHICLE_ID:-uav1}"
[[ "$id" =~ ^[A-Za-z0-9_-]+$ ]] || die "UAV_VEHICLE_ID=$id: letters, digits, _ and - only (a Zenoh key part)"
role="${1:-}"
if [ $# -gt 0 ]; then shift; fi

case "$role" in
  sitl)
    [ -n "${UAV_MAVLINK_OUT:-}" ] || die "UAV_MAVLINK_OUT is not set: where the SITL sends MAVLink, e.g. udp:companion:14540"
    outs=()
    for u in ${UAV_MAVLINK_OUT//,/ }; do
      [[ "$u" =~ ^udp:([^:]+):([0-9]+)(:[a-z]+)?$ ]] || die "UAV_MAVLINK_OUT=$u: expected udp:HOST:PORT[:onboard|normal]"
      wait_for_host "${BASH_REMATCH[1]}" "UAV_MAVLINK_OUT=$u"
      outs+=(--mavlink-out "$u")
    done
    case "${UAV_AUTOPILOT:=px4}" in px4|ardupilot) ;; *) die "UAV_AUTOPILOT=$UAV_AUTOPILOT: expected px4 or ardupilot" ;; esac
    is_number "${UAV_SPEEDUP:=1}" || die "UAV_SPEEDUP=$UAV_SPEEDUP: expected a number"
    zargs=()
    add_zenoh_args zargs
    echo "sitl" > "$role_file"
    # shellcheck disable=SC2086  # UAV_SITL_ARGS: extra arguments, split on spaces
    exec python -m sitl run --world "${UAV_WORLD:-paper}" --autopilot "$UAV_AUTOPILOT" --speedup "$UAV_SPEEDUP" \
      --vehicle-id "$id" "${outs[@]}" "${zargs[@]}" ${UAV_SITL_ARGS:-} "$@"
    ;;
  companion)
    args=(--target "${UAV_TARGET:-electric_tower}" --mavlink "${UAV_MAVLINK:-udpin:0.0.0.0:14540}" --vehicle-id "$id")
    if [ -n "${UAV_TAKEOFF:-}" ]; then
      is_number "$UAV_TAKEOFF" || die "UAV_TAKEOFF=$UAV_TAKEOFF: expected metres (unset: wait for the pilot's hand-over)"
      args+=(--takeoff "$UAV_TAKEOFF")
    fi
    if [ -n "${UAV_RECORD:-}" ]; then args+=(--record "$UAV_RECORD"); fi
    if [ -n "${UAV_CONFIG:-}" ]; then args+=(--config "$UAV_CONFIG"); fi
    if [ -n "${UAV_FOXGLOVE_PORT:-}" ]; then
      [[ "$UAV_FOXGLOVE_PORT" =~ ^[0-9]+$ ]] || die "UAV_FOXGLOVE_PORT=$UAV_FOXGLOVE_PORT: expected a port number"
      args+=(--foxglove "$UAV_FOXGLOVE_PORT" --foxglove-host 0.0.0.0)
    fi
    if [ -n "${UAV_SIGNING_KEY_FILE:-}" ]; then
      [ -r "$UAV_SIGNING_KEY_FILE" ] || die "UAV_SIGNING_KEY_FILE=$UAV_SIGNING_KEY_FILE: not a readable file"
      args+=(--signing-key-file "$UAV_SIGNING_KEY_FILE")
    fi
    zargs=()
    add_zenoh_args zargs
    echo "companion" > "$role_file"
    # shellcheck disable=SC2086
    exec python -m companion run "${args[@]}" "${zargs[@]}" -v ${UAV_COMPANION_ARGS:-} "$@"
    ;;
  router)
    rargs=()
    add_flags rargs --listen "${UAV_ZENOH_LISTEN:-tcp/0.0.0.0:7447}"
    add_flags rargs --connect "${UAV_ZENOH_CONNECT:-}"
    echo "router" > "$role_file"
    exec python -m configs.wire.zenoh_router "${rargs[@]}" "$@"
    ;;
  health)
    role_now="$(cat "$role_file" 2>/dev/null || true)"
    hargs=()
    if [ -n "${UAV_ZENOH_CONNECT:-}" ]; then
      add_flags hargs --connect "$UAV_ZENOH_CONNECT"
      hargs+=(--no-scouting --mode "${UAV_ZENOH_MODE:-peer}")
    fi
    case "$role_now" in
      sitl) exec python -m configs.wire.health "uav/$id/camera/image" "${hargs[@]}" ;;
      companion) exec python -m configs.wire.health "uav/$id/companion/status" --expect health.link=true "${hargs[@]}" ;;
      router)
        ep="${UAV_ZENOH_LISTEN:-tcp/0.0.0.0:7447}"; port="${ep##*:}"; port="${port%%,*}"
        exec python -c "import socket, sys; socket.create_connection(('127.0.0.1', int(sys.argv[1])), 3).close()" "$port" ;;
      *) echo "health: the container's main process has not started" >&2; exit 1 ;;
    esac
    ;;
  "") die "no role: sitl, companion, router or health" ;;
  *) exec "$role" "$@" ;;
esac
