# Overlay of docker/compose.yaml: a Zenoh router, and the SITL and the companion as its clients (no scouting).
# Zenoh from the host: python -m companion listen --zenoh-mode client --zenoh-connect tcp/127.0.0.1:7447 --no-zenoh-scouting
services:
  router:
    image: uav-companion
    command: ["router"]
    environment:
      UAV_ZENOH_LISTEN: tcp/0.0.0.0:7447
    ports: ["127.0.0.1:7447:7447/tcp"]
    networks: [uav]
  sitl:
    environment:
      UAV_ZENOH_CONNECT: tcp/router:7447
      UAV_ZENOH_MODE: client
    depends_on: [router]
  companion:
    environment:
      UAV_ZENOH_CONNECT: tcp/router:7447
      UAV_ZENOH_MODE: client
    depends_on: [router, sitl]
