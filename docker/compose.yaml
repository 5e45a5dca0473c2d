# The SITL and the companion on a user-defined network, finding each other by Zenoh multicast scouting:
#   docker compose -f docker/compose.yaml up --build
#   podman-compose -f docker/compose.yaml up          (Podman: images built by scripts/container-test.sh, tagged)
# Through a Zenoh router (every process its client; Zenoh reachable from the host on 127.0.0.1:7447):
#   docker compose -f docker/compose.yaml -f docker/compose.router.yaml up --build
# MAVLink and Zenoh endpoints are environment variables (docker/entrypoint.sh checks them, docker/README.md lists
# them); the health checks say when each side is up.
x-build: &build
  context: ..
  dockerfile: docker/Dockerfile
  args:
    BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim-bookworm}
    TORCH_INDEX_URL: ${TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}

services:
  sitl:
    build: {<<: *build, target: sitl}
    image: uav-sitl
    environment:
      UAV_VEHICLE_ID: uav1
      UAV_WORLD: paper
      UAV_AUTOPILOT: px4                     # or ardupilot
      UAV_MAVLINK_OUT: udp:companion:14540   # the companion's link; add ,udp:HOST:14550 for a ground station
    networks: [uav]

  companion:
    build: {<<: *build, target: companion}
    image: uav-companion
    environment:
      UAV_VEHICLE_ID: uav1
      UAV_TARGET: electric_tower
      UAV_MAVLINK: udpin:0.0.0.0:14540
      UAV_TAKEOFF: "5"                       # remove: never arm, wait for the pilot's hand-over
      UAV_RECORD: /data/record
      UAV_FOXGLOVE_PORT: "8765"
    ports: ["127.0.0.1:8765:8765/tcp"]       # Foxglove: ws://127.0.0.1:8765
    volumes: ["records:/data"]
    depends_on: [sitl]
    networks: [uav]

networks:
  uav: {}

volumes:
  records: {}
